"""The application: the command line, harness jobs and their records, trials, device checks."""

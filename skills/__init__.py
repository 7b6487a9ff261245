"""Built-in skills.

:data:`BUILTIN_SKILLS` maps each built-in skill's name (snake_case, as written in tree files)
to ``"module:Class"``; the module is imported only when a tree uses the skill. It fills
:data:`pinsert.registry.SKILLS`, together with the ``pinsert.skills`` entry point group.
Keep it a plain dict literal, one entry per line.
"""

BUILTIN_SKILLS: dict[str, str] = {
    "wait": "pinsert.skills.common:Wait",
    "succeed": "pinsert.skills.common:Succeed",
    "fail": "pinsert.skills.common:Fail",
    "log_message": "pinsert.skills.common:LogMessage",
    "set_value": "pinsert.skills.common:SetValue",
    "check_value": "pinsert.skills.common:CheckValue",
    "count": "pinsert.skills.common:Count",
}

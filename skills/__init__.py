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
    "place_connector": "pinsert.skills.procedure:PlaceConnector",
    "locate_holes": "pinsert.skills.procedure:LocateHoles",
    "acquire_pin": "pinsert.skills.procedure:AcquirePin",
    "return_pin": "pinsert.skills.procedure:ReturnPin",
    "measure_orientation": "pinsert.skills.procedure:MeasureOrientation",
    "led_touch": "pinsert.skills.procedure:LedTouch",
    "move_above_reference": "pinsert.skills.procedure:MoveAboveReference",
    "descend_to_strip": "pinsert.skills.procedure:DescendToStrip",
    "advance_to_strip": "pinsert.skills.procedure:AdvanceToStrip",
    "sidestep_to_hole": "pinsert.skills.procedure:SidestepToHole",
    "insert_to_detent": "pinsert.skills.procedure:InsertToDetent",
    "release_pin": "pinsert.skills.procedure:ReleasePin",
    "retract": "pinsert.skills.recovery:Retract",
    "set_light": "pinsert.skills.recovery:SetLight",
    "check_lighting": "pinsert.skills.recovery:CheckLighting",
    "adjust_lighting": "pinsert.skills.recovery:AdjustLighting",
    "check_detent_depth": "pinsert.skills.recovery:CheckDetentDepth",
    "begin_wire": "pinsert.skills.recovery:BeginWire",
    "record_inserted": "pinsert.skills.recovery:RecordInserted",
    "skip_hole": "pinsert.skills.recovery:SkipHole",
}

"""The failsafes (docs/failsafes.md): what each watches, when it fires, what it does.

actions.py: ArduRover's action numbers and their fall-backs; trigger.py: the GCS
failsafe's timing (Rover's failsafe_trigger); battery.py: low and critical levels;
fence.py: breach detection and FENCE_STATUS; checks.py: the vehicle's side (a mixin).
"""

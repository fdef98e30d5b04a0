"""The clock checks of recordings read message by message from one file (ROS bags, RealSense, video, stereo)."""

from __future__ import annotations

# Frames further apart than this in a recording's own clock are reported as a clock jump (warning, not an error).
CLOCK_JUMP_S = 2.0


def clock_warnings(timestamps: list[float], *, what: str) -> tuple[list[int], list[str]]:
    """Indices of `timestamps` (seconds, in recording order) to keep, and warnings for the clock's faults.

    A stamp not later than the last kept one (the clock stepped back, or a duplicate) is dropped; a forward step
    longer than CLOCK_JUMP_S is kept but reported.
    """
    kept: list[int] = []
    backwards = 0
    jumps: list[str] = []
    for index, stamp in enumerate(timestamps):
        if kept and stamp <= timestamps[kept[-1]]:
            backwards += 1
            continue
        if kept and stamp - timestamps[kept[-1]] > CLOCK_JUMP_S:
            jumps.append(f"{what}: clock jumps forward {stamp - timestamps[kept[-1]]:.2f} s at message {index}")
        kept.append(index)
    warnings = list(jumps)
    if backwards:
        warnings.append(f"{what}: skipped {backwards} message(s) whose timestamp steps back or repeats")
    return kept, warnings

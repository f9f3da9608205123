"""Unit constants: the lengths of the clock's periods, in seconds.

Times are Unix seconds (UTC) everywhere; durations are seconds with an ``_s`` suffix.
"""

from __future__ import annotations

#: Seconds in an hour.
HOUR_S = 3600.0
#: Seconds in a day.
DAY_S = 86400.0
#: Seconds in a week.
WEEK_S = 7 * DAY_S

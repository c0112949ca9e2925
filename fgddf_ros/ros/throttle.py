"""Log throttling by reason, with counts: at most one line per reason per period under any flood."""
import time


class ReasonThrottle:
    """``log(reason, text)`` emits at most one line per ``reason`` every ``period`` seconds (wall);
    the next line says how many were suppressed meanwhile.

    Parameters
    ----------
    emit : callable(str)
        E.g. ``rospy.logwarn``.
    period : float
    """

    def __init__(self, emit, period=5.0):
        self.emit, self.period = emit, float(period)
        self.last = {}         # reason -> wall time of the last line
        self.suppressed = {}   # reason -> lines not emitted since

    def log(self, reason, text):
        now = time.monotonic()
        t = self.last.get(reason)
        if t is not None and now - t < self.period:
            self.suppressed[reason] = self.suppressed.get(reason, 0) + 1
            return False
        n = self.suppressed.pop(reason, 0)
        self.last[reason] = now
        self.emit(text + (" (%d more like this in the last %.0f s)" % (n, now - t) if n else ""))
        return True

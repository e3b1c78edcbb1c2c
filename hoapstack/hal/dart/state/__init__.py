"""What a simulated world holds between ticks: the state a tick leaves behind (``tick``),
its checks (``divergence``) and the settled t = 0 state kept per process (``settled``)."""

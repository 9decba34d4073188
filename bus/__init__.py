"""Everything that crosses a process boundary: frames, codec, transports, clock and config.

Every process (controller, plant, supervisor, bridge) imports this package and nothing of the
others, so the frame format, the clock and the configuration model exist exactly once.
"""

"""The transports behind bus.transport.Transport."""

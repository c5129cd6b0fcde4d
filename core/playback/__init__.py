"""Real-time playback: engine, safety layer and the sink interface."""

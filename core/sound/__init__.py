"""Sound: soundtracks on motions, audio outputs and the audio clock, audio-driven joints, voice commands.

No Qt here (the architecture test enforces it). See docs/sound.md.
"""

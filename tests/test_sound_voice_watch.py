"""The show says at once when its voice input is no longer heard (the voice stop no longer listens)."""

from __future__ import annotations

from types import SimpleNamespace

from core.cli.show import VoiceWatch


def _source(**kw):
    return SimpleNamespace(**{"name": "http://phone:8080/audio.wav", "blocks": 0, "error": None, "running": True, **kw})


def test_a_stall_an_end_or_an_error_is_said_once(capsys):
    now = [0.0]
    src = _source()
    watch = VoiceWatch(src, stall_s=2.0, clock=lambda: now[0])
    for t in (0.5, 1.0, 1.5):          # audio keeps coming: nothing said
        now[0] = t
        src.blocks += 10
        assert watch() is False
    now[0] = 3.0                        # 1.5 s without audio: still nothing
    watch()
    assert capsys.readouterr().err == ""
    now[0] = 3.6                        # 2.1 s without audio
    watch()
    err = capsys.readouterr().err
    assert "no longer heard (no audio for 2 s)" in err and "http://phone:8080/audio.wav" in err
    now[0] = 9.0
    watch()
    assert capsys.readouterr().err == ""            # once


def test_an_ended_or_failed_input_is_said(capsys):
    VoiceWatch(_source(running=False))()
    assert "(it ended)" in capsys.readouterr().err
    VoiceWatch(_source(error="http://phone:8080/audio.wav: the stream stopped (reset)"))()
    assert "the stream stopped (reset)" in capsys.readouterr().err

"""espeak-ng's C API through ctypes, run as a small worker process (`python -m pipeline.data.espeak_engine`).

The library and its voice data come from the PyPI wheel `espeakng-loader`. It is initialised for synchronous
output with phoneme events; a synthesis callback collects the 16-bit samples and the events of every
`espeak_Synth` call: WORD events open a word, PHONEME events carry the phoneme's name (primary stress as a
leading `'`) and its start in ms.

Why a process of its own: espeak-ng keeps its waveform generator's state (glottal phase, pitch) in static
variables that neither espeak_Terminate nor espeak_Initialize reset, so an utterance depends on every
utterance spoken before it in the process. A fresh worker per take makes a take depend only on its own
sentences, whatever was synthesised before (and in whatever order takes are made).

Protocol: one JSON object per line on stdin ({"text", "voice", "rate", "pitch", "range", "wordgap"}), one
per line on stdout ({"sample_rate", "samples": base64 of int16 little-endian, "events": [[kind, ms, name]]}
or {"error": message}). Only the standard library is imported, so the worker starts in tens of ms.
"""
from __future__ import annotations

import base64
import ctypes
import json
import sys
from typing import Any

# speak_lib.h
_AUDIO_OUTPUT_SYNCHRONOUS = 2
_INITIALIZE_PHONEME_EVENTS = 0x0001
_INITIALIZE_DONT_EXIT = 0x8000
_EVENT_LIST_TERMINATED, _EVENT_WORD, _EVENT_PHONEME = 0, 1, 7
_POS_CHARACTER, _CHARS_UTF8 = 1, 1
_PARAM = {"rate": 1, "pitch": 3, "range": 4, "wordgap": 7}


class _Event(ctypes.Structure):
    """espeak_EVENT (speak_lib.h); `id` is the union, read as the phoneme name's 8 bytes."""

    _fields_ = [("type", ctypes.c_int), ("unique_identifier", ctypes.c_uint), ("text_position", ctypes.c_int),
                ("length", ctypes.c_int), ("audio_position", ctypes.c_int), ("sample", ctypes.c_int),
                ("user_data", ctypes.c_void_p), ("id", ctypes.c_char * 8)]


_CALLBACK = ctypes.CFUNCTYPE(ctypes.c_int, ctypes.POINTER(ctypes.c_short), ctypes.c_int, ctypes.POINTER(_Event))


class Engine:
    """The espeak-ng library of this process, initialised for synchronous output with phoneme events."""

    def __init__(self) -> None:
        import espeakng_loader

        lib = ctypes.CDLL(espeakng_loader.get_library_path())
        lib.espeak_Initialize.argtypes = [ctypes.c_int, ctypes.c_int, ctypes.c_char_p, ctypes.c_int]
        lib.espeak_SetVoiceByName.argtypes = [ctypes.c_char_p]
        lib.espeak_SetParameter.argtypes = [ctypes.c_int, ctypes.c_int, ctypes.c_int]
        lib.espeak_Synth.argtypes = [ctypes.c_char_p, ctypes.c_size_t, ctypes.c_uint, ctypes.c_int, ctypes.c_uint,
                                     ctypes.c_uint, ctypes.c_void_p, ctypes.c_void_p]
        rate = lib.espeak_Initialize(_AUDIO_OUTPUT_SYNCHRONOUS, 0, espeakng_loader.get_data_path().encode(),
                                     _INITIALIZE_PHONEME_EVENTS | _INITIALIZE_DONT_EXIT)
        if rate <= 0:
            raise RuntimeError(f"espeak-ng failed to initialise (code {rate})")
        self.lib, self.sample_rate = lib, int(rate)
        self._chunks: list[bytes] = []
        self._events: list[list[Any]] = []
        self._callback = _CALLBACK(self._collect)  # kept referenced: the library calls it
        lib.espeak_SetSynthCallback(self._callback)

    def _collect(self, wav: Any, n: int, events: Any) -> int:
        if n > 0:
            self._chunks.append(ctypes.string_at(wav, 2 * n))
        i = 0
        while events[i].type != _EVENT_LIST_TERMINATED:
            e = events[i]
            if e.type == _EVENT_WORD:
                self._events.append(["word", float(e.audio_position), ""])
            elif e.type == _EVENT_PHONEME:
                self._events.append(["phoneme", float(e.audio_position),
                                     bytes(e.id).split(b"\0")[0].decode("utf-8", "replace")])
            i += 1
        return 0

    def speak(self, text: str, voice: str, rate: int, pitch: int, pitch_range: int, word_gap: int) -> dict[str, Any]:
        """Synthesise `text` with `voice` (e.g. 'en-us+m3'): sample rate, int16 samples (bytes) and events."""
        lib = self.lib
        if lib.espeak_SetVoiceByName(voice.encode()) != 0:
            raise ValueError(f"espeak-ng has no voice {voice!r}")
        for name, value in (("rate", rate), ("pitch", pitch), ("range", pitch_range), ("wordgap", word_gap)):
            lib.espeak_SetParameter(_PARAM[name], int(value), 0)
        self._chunks, self._events = [], []
        data = text.encode("utf-8")
        err = lib.espeak_Synth(data, len(data) + 1, 0, _POS_CHARACTER, 0, _CHARS_UTF8, None, None)
        lib.espeak_Synchronize()
        if err != 0:
            raise RuntimeError(f"espeak-ng failed to synthesise (code {err}) with voice {voice!r}")
        return {"sample_rate": self.sample_rate, "samples": b"".join(self._chunks), "events": self._events}


def main() -> None:
    """Serve requests from stdin until it closes."""
    engine = Engine()
    for line in sys.stdin:
        try:
            req = json.loads(line)
            out = engine.speak(req["text"], req["voice"], req["rate"], req["pitch"], req["range"], req["wordgap"])
            out["samples"] = base64.b64encode(out["samples"]).decode("ascii")
        except (ValueError, RuntimeError, KeyError) as err:
            out = {"error": str(err)}
        sys.stdout.write(json.dumps(out) + "\n")
        sys.stdout.flush()


if __name__ == "__main__":
    main()

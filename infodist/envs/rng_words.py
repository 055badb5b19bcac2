"""numpy's bounded integer draws, value for value, without numpy's per-call overhead.

Drawing one MultiRoom layout calls ``Generator.integers(low, high)`` ~38 times, and each call
spends ~1.6 us on argument handling and scalar boxing around a few nanoseconds of PCG64.
:class:`WordStream` takes the generator's 32-bit words in blocks (``random_raw``, in C) and
applies numpy's own bounded-integer algorithm to them (Lemire's multiply-and-reject,
``buffered_bounded_lemire_uint32`` in numpy's ``distributions.c``), so ``below(n)`` returns
what ``integers(0, n)`` would, from the same words of the stream. :meth:`WordStream.sync`
then sets the bit generator to the state numpy itself would have reached, so code that goes
on with the generator sees no difference (``tests/test_rng_words.py``).
"""

from __future__ import annotations

from typing import Any

import numpy as np

_WORD = 0xFFFFFFFF
_BLOCK = 16  # raw 64-bit draws per refill (two words each)


class WordStream:
    """Scalar bounded draws from ``generator`` (a ``numpy.random.Generator`` on PCG64).

    While a stream is open, draw only through it; :meth:`sync` (or leaving a ``with``
    block) hands the generator back in the exact state numpy's own calls would leave."""

    def __init__(self, generator: np.random.Generator) -> None:
        bits = generator.bit_generator
        if not isinstance(bits, np.random.PCG64):
            raise TypeError(f"WordStream needs a PCG64 generator, not {type(bits).__name__}")
        self._bits = bits
        self._start: dict[str, Any] = bits.state
        # PCG64's next_uint32 hands out the high half it kept from its last split draw first
        self._held = int(self._start["has_uint32"])
        self._words: list[int] = [int(self._start["uinteger"])] if self._held else []
        self._used = 0
        self._open = True

    def _refill(self) -> None:
        words = self._words
        for raw in self._bits.random_raw(_BLOCK).tolist():
            words.append(raw & _WORD)  # next_uint32: the low half of a draw first,
            words.append(raw >> 32)  # then the high half, kept for the next call

    def below(self, n: int) -> int:
        """``int(generator.integers(0, n))`` for ``1 <= n < 2**32``; ``n == 1`` draws
        nothing, as in numpy."""
        if n == 1:
            return 0
        if not 1 < n <= _WORD:
            raise ValueError(f"WordStream.below needs 1 <= n < 2**32, got {n}")
        if self._used == len(self._words):
            self._refill()
        product = self._words[self._used] * n
        self._used += 1
        if product & _WORD < n:  # numpy's rejection step, only ever in this low tail
            threshold = (_WORD + 1 - n) % n
            while product & _WORD < threshold:
                if self._used == len(self._words):
                    self._refill()
                product = self._words[self._used] * n
                self._used += 1
        return product >> 32

    def integers(self, low: int, high: int) -> int:
        """``int(generator.integers(low, high))`` for scalar ``low < high``."""
        return low + self.below(high - low)

    def sync(self) -> None:
        """Set the bit generator to the state numpy would have after these draws: advanced
        past every raw draw a used word came from, holding the high half of the last one if
        only its low half was used (``uinteger`` keeps the last split draw's high half, as
        numpy's ``next_uint32`` leaves it)."""
        if not self._open:
            return
        self._open = False
        halves = self._used - self._held  # words taken from raw draws
        if halves <= 0:  # no refill happened (it only precedes taking a raw word)
            if self._used:  # PCG64's held word was used
                self._bits.state = dict(self._start, has_uint32=0)
            return
        raws, odd = divmod(halves, 2)
        self._bits.state = self._start
        self._bits.advance(raws + odd)
        state = self._bits.state
        state["has_uint32"] = odd
        state["uinteger"] = self._words[self._held + halves - 1 + odd]
        self._bits.state = state

    def __enter__(self) -> WordStream:
        return self

    def __exit__(self, *exc: object) -> None:
        self.sync()

"""Whether a read lets numpy ask for transparent huge pages: only where the kernel has the
blocks free (``/proc/buddyinfo``), so that no fault compacts memory."""

from __future__ import annotations

import numpy as np

from rigctl.recording import _reader

# the format of /proc/buddyinfo (Linux, mm/vmstat.c): per zone, free blocks of 2^0 .. 2^10 pages
BUDDYINFO = """\
Node 0, zone      DMA      0      0      0      0      0      0      0      0      1      1      3
Node 0, zone    DMA32      3      4      4      2      0      2      0      2      3      2    752
Node 0, zone   Normal  25458  19736  12485   7406   5128   5412   2474   1471    921    445    662
"""


def test_the_free_blocks_of_a_huge_page_or_more_are_counted():
    # 4 kB pages: order 9 is 2 MB, order 10 4 MB; order 8 (1 MB) and below hold no huge page
    mib = 1 << 20
    order9 = 1 + 2 + 445  # DMA, DMA32, Normal
    order10 = 3 + 752 + 662
    assert _reader.free_huge_bytes(BUDDYINFO, page=4096) == order9 * 2 * mib + order10 * 4 * mib
    assert _reader.free_huge_bytes("", page=4096) == 0


def _hint_inside(monkeypatch, free: int, needed: int) -> bool:
    setter = getattr(np._core.multiarray, "_set_madvise_hugepage")  # noqa: B009
    monkeypatch.setattr(_reader, "free_huge_bytes", lambda *args, **kwargs: free)
    before = setter(True)
    try:
        with _reader.small_pages(needed):
            inside = setter(True)  # returns the state it replaces
            setter(inside)
        after = setter(before)
    finally:
        setter(before)
    assert after is True  # set back when the block ends
    return bool(inside)


def test_the_hint_is_kept_only_with_the_blocks_free(monkeypatch):
    need = 100 << 20
    assert _hint_inside(monkeypatch, _reader.HUGE_PAGE_MARGIN * need, need)
    assert not _hint_inside(monkeypatch, _reader.HUGE_PAGE_MARGIN * need - 1, need)
    assert not _hint_inside(monkeypatch, 10**15, None)  # no size given: small pages

"""The packed parameter vectors of the kernels are laid out from one declaration each."""
from __future__ import annotations

import pytest

from ftform_env import kernel_layout as L


def test_slots_lay_fields_end_to_end():
    offsets, size = L.slots("P_", (("A", 1, ""), ("B", 3, ""), ("C", 2, "")))
    assert offsets == {"P_A": 0, "P_B": 1, "P_C": 4} and size == 6


@pytest.mark.parametrize("fields,match", [
    ((("A", 1, ""), ("A", 2, "")), "declared twice"),
    ((("A", 0, ""),), "size must be"),
    ((("A", 1.0, ""),), "size must be"),
])
def test_slots_refuse_a_bad_declaration(fields, match):
    with pytest.raises(ValueError, match=match):
        L.slots("P_", fields)


def _published(module, prefix, fields):
    offsets, size = L.slots(prefix, fields)
    return offsets, size, {k: getattr(module, k) for k in offsets}


def test_the_core_vectors_follow_their_declarations():
    offsets, size, got = _published(L, "IP_", L.INT_PARAMS)
    assert got == offsets and size == L.IP_SIZE == len(L.INT_PARAMS)
    assert sorted(got.values()) == list(range(L.IP_SIZE))  # one slot each, no gaps
    offsets, size, got = _published(L, "FP_", L.FLOAT_PARAMS)
    assert got == offsets and size == L.FP_FIXED == len(L.FLOAT_PARAMS)
    assert all(meaning for _, _, meaning in L.INT_PARAMS + L.FLOAT_PARAMS)


def test_the_fixed_time_act_vectors_follow_their_declaration():
    pytest.importorskip("numba")
    from baselines import _kernels_numba as K

    offsets, size, got = _published(K, "I_", K.INT_PARAMS)
    assert got == offsets and size == K.I_SIZE
    offsets, size, got = _published(K, "F_", K.FLOAT_PARAMS)
    assert got == offsets and size == K.F_SIZE
    # the observer's two channels of seven gains, the surfaces' 2 + 3 and the reaching laws' 7
    assert K.F_SA_K - K.F_OBS == 14 and K.F_RP - K.F_RA == 7 and K.F_SIZE - K.F_SCALE == 2

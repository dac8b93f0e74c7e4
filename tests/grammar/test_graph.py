"""Tests of glso.grammar.graph: attribute sets' ``replace``."""

from __future__ import annotations

import dataclasses

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from glso.grammar.graph import EDGE_ATTR_NAMES, NODE_ATTR_NAMES, EdgeAttrs, JointType, NodeAttrs, Shape

_NODE = NodeAttrs(label="l", shape=Shape.CAPSULE, length=0.2, color=(0.1, 0.2, 0.3))
_EDGE = EdgeAttrs(id="e", type=JointType.HINGE, limits=(-1.0, 1.0), mirror=True)
_VALUES = st.one_of(st.text(max_size=3), st.floats(0, 1), st.booleans())


@settings(deadline=None)
@given(data=st.data())
def test_replace_is_dataclasses_replace(data):
    for attrs, names in ((_NODE, NODE_ATTR_NAMES), (_EDGE, EDGE_ATTR_NAMES)):
        keys = data.draw(st.lists(st.sampled_from(names), unique=True, max_size=4))
        changes = {key: data.draw(_VALUES) for key in keys}
        new = attrs.replace(**changes)
        made = dataclasses.replace(attrs, **changes)
        assert new == made and type(new) is type(attrs) and repr(new) == repr(made)
        assert hash(new) == hash(made)
        with pytest.raises(dataclasses.FrozenInstanceError):
            new.label = "x"  # (the copy's slots are set directly: it is as frozen as any)
        assert attrs.replace() == attrs


def test_replace_refuses_an_unknown_field_as_dataclasses_does():
    with pytest.raises(TypeError, match="unexpected keyword argument 'nope'"):
        _NODE.replace(nope=1)
    with pytest.raises(TypeError, match="unexpected keyword argument 'nope'"):
        dataclasses.replace(_NODE, nope=1)

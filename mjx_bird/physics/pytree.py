"""Frozen dataclasses that are JAX pytrees: ``@dataclass`` and ``field(pytree_node=False)``,
the interface of ``flax.struct`` without importing flax (whose import, 0.3 s, loads
``flax.linen``, which the physics core does not use).

``broadcast(tree, n)``: the tree shared by n members, every leaf with a leading member axis.

Fields are pytree leaves (traced, differentiable) unless declared ``field(pytree_node=False)``,
which makes them static: part of the tree's structure, compared by ``==`` and hashed when a
jitted function is looked up. Instances are immutable; ``x.replace(name=value)`` returns a copy.

Part of the physics core's floor: it imports nothing of the package.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp


def field(pytree_node: bool = True, **kwargs):
    """A ``dataclasses.field``; ``pytree_node=False`` makes it static."""
    return dataclasses.field(metadata={"pytree_node": pytree_node}, **kwargs)


def dataclass(cls=None, **kwargs):
    """``dataclasses.dataclass(frozen=True)`` registered as a pytree, with ``replace``."""
    if cls is None:
        return lambda c: dataclass(c, **kwargs)
    kwargs.setdefault("frozen", True)
    cls = dataclasses.dataclass(cls, **kwargs)
    fields = dataclasses.fields(cls)
    data = [f.name for f in fields if f.metadata.get("pytree_node", True)]
    meta = [f.name for f in fields if not f.metadata.get("pytree_node", True)]
    cls.replace = lambda self, **changes: dataclasses.replace(self, **changes)
    return jax.tree_util.register_dataclass(cls, data_fields=data, meta_fields=meta)


def broadcast(tree, n: int):
    """``tree`` shared by n members: every leaf with a leading member axis of n (a view, no
    copy)."""
    return jax.tree.map(lambda x: jnp.broadcast_to(jnp.asarray(x), (n, *jnp.shape(x))), tree)

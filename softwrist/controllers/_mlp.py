"""The one multilayer perceptron of softwrist (the paper's eq. (2) network).

Every place that evaluates the network goes through [`TanhMLP`][]: the neuro-controller, the
adaptive controller (which adapts on `hidden(x)`), the supervised and end-to-end training, the
JAX twin of an exported rig file, and the export itself. The rig's numpy runtime evaluates the
same equations in `softwrist_rig` (it must not import JAX); `tests/test_export.py` checks that the
two agree.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import final

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float, PRNGKeyArray

__all__ = ["ACTIVATIONS", "PRODUCTS", "TanhMLP", "with_products"]

#: activation names per layer, as in the rig's weight format.
ACTIVATIONS = ("tanh", "identity")
#: how a layer's `W h` is evaluated (`TanhMLP.products`).
PRODUCTS = ("sum", "dot")


@final
class TanhMLP(eqx.Module):
    """`y = act_L(W_L h_{L-1} + b_L)`, `h_l = act_l(W_l h_{l-1} + b_l)`, `h_0 = x`, with every
    activation `tanh` unless told otherwise (MATLAB's `tansig`). The output is in `[-1, 1]` for a
    tanh output layer; a controller multiplies it by its current limit (A).

    Build a randomly initialised one with `TanhMLP.init(sizes, key)` (equinox's default uniform
    initialisation), or from arrays with `TanhMLP.from_arrays`.

    **Fields:** `layers` (tuple of `eqx.nn.Linear`), `activations` (static tuple of names from
    `ACTIVATIONS`, one per layer), `products` (static, from `PRODUCTS`; default `"sum"`): how
    each layer's `W h` is evaluated. The two give the same network to rounding; they differ in
    speed only:
    - `"sum"`, a broadcast multiply and a sum, fuses with the activation before it: the fastest
      for one episode and for small batches (`simulate`, `compare`, the training, the HIL);
    - `"dot"`, a matrix product, becomes one matrix-matrix product over the batch under `vmap`:
      the fastest for wide batches (`softwrist sweep`; `benchmarks/README.md` has the A/B).

    [`with_products`][softwrist.controllers.with_products] switches every network in a
    controller.
    """

    layers: tuple[eqx.nn.Linear, ...]
    activations: tuple[str, ...] = eqx.field(static=True)
    products: str = eqx.field(static=True, default="sum")

    def __check_init__(self):
        if len(self.layers) == 0:
            raise ValueError("TanhMLP needs at least one layer")
        if len(self.activations) != len(self.layers):
            raise ValueError(f"{len(self.layers)} layers but {len(self.activations)} activations")
        bad = [a for a in self.activations if a not in ACTIVATIONS]
        if bad:
            raise ValueError(f"unknown activation(s) {bad}; choose from {ACTIVATIONS}")
        if self.products not in PRODUCTS:
            raise ValueError(f"unknown products {self.products!r}; choose from {PRODUCTS}")

    @staticmethod
    def init(sizes: Sequence[int], key: PRNGKeyArray) -> TanhMLP:
        """Random weights for layer sizes `(n_in, h_1, ..., n_out)` (all tanh)."""
        sizes = tuple(int(s) for s in sizes)
        if len(sizes) < 2 or min(sizes) < 1:
            raise ValueError(f"sizes must be >= 2 positive layer widths, got {sizes}")
        keys = jax.random.split(key, len(sizes) - 1)
        dtype = jnp.result_type(float)
        layers = tuple(
            eqx.nn.Linear(i, o, key=k, dtype=dtype) for i, o, k in zip(sizes[:-1], sizes[1:], keys)
        )
        return TanhMLP(layers=layers, activations=("tanh",) * len(layers))

    @staticmethod
    def from_arrays(
        weights: Sequence[ArrayLike],
        biases: Sequence[ArrayLike],
        activations: Sequence[str] | None = None,
    ) -> TanhMLP:
        """From `W_l` (out, in) and `b_l` (out,) arrays (e.g. a rig weight file)."""
        if len(weights) != len(biases):
            raise ValueError(f"{len(weights)} weight matrices but {len(biases)} bias vectors")
        sizes = [np.shape(weights[0])[1], *(np.shape(w)[0] for w in weights)]
        skel = TanhMLP.init(sizes, jax.random.PRNGKey(0))
        layers = []
        for i, (lin, w, b) in enumerate(zip(skel.layers, weights, biases)):
            w, b = jnp.asarray(w, dtype=lin.weight.dtype), jnp.asarray(b, dtype=lin.weight.dtype)
            if w.shape != lin.weight.shape or lin.bias is None or b.shape != lin.bias.shape:
                raise ValueError(f"layer {i}: weight {w.shape} / bias {b.shape} do not chain")
            layers.append(eqx.tree_at(lambda m: (m.weight, m.bias), lin, (w, b)))
        acts = ("tanh",) * len(layers) if activations is None else tuple(activations)
        return TanhMLP(layers=tuple(layers), activations=acts)

    @property
    def sizes(self) -> list[int]:
        """Layer widths `[n_in, h_1, ..., n_out]`."""
        return [
            int(self.layers[0].in_features),
            *(int(layer.out_features) for layer in self.layers),
        ]

    @staticmethod
    def _act(name: str, z):
        return jnp.tanh(z) if name == "tanh" else z

    def _affine(self, layer: eqx.nn.Linear, h: Float[Array, " n"]) -> Float[Array, " m"]:
        """`layer(h)` (`W h + b`). As `"sum"`, a broadcast multiply and a sum: XLA:CPU fuses it
        with the activation before it into one kernel, where a tiny dot is a kernel of its own;
        the network's share of a 1 kHz tick goes from 9 kernels to 3. As `"dot"`, one product
        for a whole batch under `vmap` (`benchmarks/README.md`)."""
        if h.shape != layer.weight.shape[1:]:  # a broadcast would accept a wrong width silently
            raise ValueError(
                f"the layer takes inputs of shape {layer.weight.shape[1:]}, got {h.shape}"
            )
        if self.products == "dot":
            z = layer.weight @ h
        else:
            z = jnp.sum(layer.weight * h[None, :], axis=1)
        return z if layer.bias is None else z + layer.bias

    def hidden(self, x: Float[Array, " n_in"]) -> Float[Array, " h"]:
        """The last hidden layer's activations (`x` itself for a one-layer network)."""
        h = x
        for layer, act in zip(self.layers[:-1], self.activations[:-1]):
            h = self._act(act, self._affine(layer, h))
        return h

    def head(self, h: Float[Array, " h"]) -> Float[Array, " n_out"]:
        """The output layer's pre-activation `W_L h + b_L`."""
        return self._affine(self.layers[-1], h)

    def output(self, z: Float[Array, " n_out"]) -> Float[Array, " n_out"]:
        """The output layer's activation of a pre-activation `z`."""
        return self._act(self.activations[-1], z)

    def __call__(self, x: Float[Array, " n_in"]) -> Float[Array, " n_out"]:
        return self.output(self.head(self.hidden(x)))


def with_products(tree, products: str):
    """`tree` (a controller, or any pytree) with every [`TanhMLP`][] in it evaluating its layers
    as `products` (`"sum"` or `"dot"`, see `TanhMLP.products`); the weights are the same
    arrays."""
    if products not in PRODUCTS:
        raise ValueError(f"unknown products {products!r}; choose from {PRODUCTS}")

    def switch(node):
        if not isinstance(node, TanhMLP):
            return node
        return TanhMLP(layers=node.layers, activations=node.activations, products=products)

    return jax.tree.map(switch, tree, is_leaf=lambda x: isinstance(x, TanhMLP))

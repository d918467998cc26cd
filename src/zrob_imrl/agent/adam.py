"""``torch.optim.Adam.step`` for the paper's tiny networks, without the optimizer's per-call machinery.

On networks of 20-150 units one ``Adam.step()`` costs more in Python (profiler hooks,
``_init_group``, tensor grouping, argument checks) than in arithmetic: 66 us for the
fused kernel on the actor, of which the kernel is 30 us; 157 us for the internal
model's ``foreach`` step.  :func:`adam_step` calls the same kernels with the same
arguments in the same order as ``torch.optim.adam`` does (``_fused_adam`` and
``_multi_tensor_adam`` of the pinned torch), on the optimizer's own state tensors, so
the parameters, the moments and ``state_dict()`` are bit for bit what ``opt.step()``
gives (``tests/test_ddpg.py`` checks it over many steps for both kinds).  Anything
else (a first step that creates the state, a parameter without a gradient, amsgrad,
weight decay, several parameter groups, another torch than the pinned 2.13 whose private
kernels these are, ...) goes through ``opt.step()`` itself.

:class:`Adam` (made by :func:`make_adam`) is the optimizer the agent and the internal
model use: ``torch.optim.Adam``'s parameter group, state, ``state_dict()`` and
``load_state_dict()`` to the byte (a checkpoint of either loads into the other), stepped by
those kernels, first step included.  It exists because constructing any ``torch.optim``
optimizer imports ``torch._dynamo`` (its ``add_param_group`` is wrapped by
``torch._disable_dynamo``): 1.3-1.5 s of CPU in every process that trains, resumes, plays a
checkpoint or runs a sweep task, for a module the project never uses.  With another torch
than the pinned one, :func:`make_adam` returns ``torch.optim.Adam`` itself.
"""

from __future__ import annotations

from collections import defaultdict
from copy import deepcopy
from typing import Any, Iterable

import torch

_PLAIN = {"amsgrad": False, "maximize": False, "capturable": False, "differentiable": False,
          "decoupled_weight_decay": False}
_ONE = torch.tensor(1.0)  # what _multi_tensor_adam adds to CPU step counters (a fresh tensor(1.0) there)
#: the torch whose ``adam.py`` this copies (the project's pinned one); any other: ``opt.step()``
_SAME_TORCH = torch.__version__.split("+")[0].startswith("2.13.")


class _Lists:
    """The optimizer's state tensors in parameter order, for as long as its state is the same."""

    def __init__(self, opt: Any, params: list[torch.Tensor]) -> None:
        self.state = opt.state
        states = [opt.state[p] for p in params]
        self.steps = [s["step"] for s in states]
        self.exp_avgs = [s["exp_avg"] for s in states]
        self.exp_avg_sqs = [s["exp_avg_sq"] for s in states]
        self.ids = [id(s["step"]) for s in states]

    def fresh(self, opt: Any, params: list[torch.Tensor]) -> bool:
        return self.state is opt.state and all(
            id(opt.state[p].get("step")) == i for p, i in zip(params, self.ids))


def _plain(opt: Any) -> bool:
    if not _SAME_TORCH or len(opt.param_groups) != 1:
        return False
    g = opt.param_groups[0]
    return (all(bool(g.get(k, v)) == v for k, v in _PLAIN.items()) and g["weight_decay"] == 0
            and (g["fused"] or g["foreach"]) and not isinstance(g["lr"], torch.Tensor)
            and not any(isinstance(b, torch.Tensor) for b in g["betas"])
            and getattr(opt, "grad_scale", None) is None and getattr(opt, "found_inf", None) is None)


def adam_step(opt: Any) -> None:
    """One step of ``opt``, bit-identical to ``opt.step()`` (see the module docstring)."""
    if isinstance(opt, Adam):
        opt.step()
        return
    if not _plain(opt):
        opt.step()
        return
    g = opt.param_groups[0]
    params = g["params"]
    grads = [p.grad for p in params]
    if any(x is None for x in grads) or any(len(opt.state.get(p, ())) == 0 for p in params):
        opt.step()  # creates the state (or skips the gradient-less parameters) as torch does
        return
    lists = getattr(opt, "_zrob_lists", None)
    if lists is None or not lists.fresh(opt, params):
        lists = opt._zrob_lists = _Lists(opt, params)
    adam_kernels(g, params, grads, lists.exp_avgs, lists.exp_avg_sqs, lists.steps)


class Adam:
    """``torch.optim.Adam(params, lr, betas, eps, fused=True)`` or ``(..., foreach=True)`` on
    one group of float parameters, without ``torch.optim`` (see the module docstring).

    The group, the state (keyed by parameter, made at a parameter's first step as torch
    makes it), ``state_dict()`` and ``load_state_dict()`` are torch's, step by step and key
    by key; ``step()`` runs the kernels ``torch.optim.adam`` runs (:func:`adam_kernels`) on
    the parameters that have a gradient, as torch skips the others.  Only the plain
    optimizer: no weight decay, amsgrad, maximize, capturable or differentiable option.
    """

    def __init__(self, params: Iterable[torch.Tensor], lr: float = 1e-3,
                 betas: tuple[float, float] = (0.9, 0.999), eps: float = 1e-8, *,
                 foreach: bool | None = None, fused: bool | None = None) -> None:
        if bool(foreach) == bool(fused):
            raise ValueError("Adam: exactly one of foreach and fused")
        if not 0.0 <= lr:
            raise ValueError(f"Invalid learning rate: {lr}")
        if not 0.0 <= eps:
            raise ValueError(f"Invalid epsilon value: {eps}")
        for i, b in enumerate(betas):
            if not 0.0 <= b < 1.0:
                raise ValueError(f"Invalid beta parameter at index {i}: {b}")
        self.defaults = {"lr": lr, "betas": tuple(betas), "eps": eps, "weight_decay": 0, "amsgrad": False,
                         "maximize": False, "foreach": foreach, "capturable": False, "differentiable": False,
                         "fused": fused, "decoupled_weight_decay": False}
        self.state: defaultdict[Any, dict] = defaultdict(dict)
        group: dict[str, Any] = {"params": list(params)}
        if len({id(p) for p in group["params"]}) != len(group["params"]):
            raise ValueError("Adam: a parameter appears twice")
        for k, v in self.defaults.items():
            group.setdefault(k, v)
        self.param_groups = [group]
        self._lists: _Lists | None = None

    def step(self) -> None:
        """One Adam step of every parameter that has a gradient, bit for bit ``torch.optim.Adam``'s."""
        g = self.param_groups[0]
        full = g["params"]
        params = full if all(p.grad is not None for p in full) else [p for p in full if p.grad is not None]
        if not params:
            return
        lists = self._lists if params is full else None   # the cached lists are the full group's
        if lists is None or not lists.fresh(self, params):
            for p in params:
                adam_state(self, p)
            lists = _Lists(self, params)
            if params is full:
                self._lists = lists
        adam_kernels(g, params, [p.grad for p in params], lists.exp_avgs, lists.exp_avg_sqs, lists.steps)

    def zero_grad(self, set_to_none: bool = True) -> None:
        """The gradients set to None (``set_to_none=False``: zeroed)."""
        for p in self.param_groups[0]["params"]:
            if p.grad is not None:
                if set_to_none:
                    p.grad = None
                else:
                    p.grad.requires_grad_(False)
                    p.grad.zero_()

    def state_dict(self) -> dict[str, Any]:
        """``torch.optim.Optimizer.state_dict()``: the state by parameter index, the group
        with its parameters as indices (last, as torch packs it)."""
        group = self.param_groups[0]
        index = {id(p): i for i, p in enumerate(group["params"])}
        packed = {k: v for k, v in group.items() if k != "params"}
        packed["params"] = list(range(len(group["params"])))
        state = {(index[id(k)] if isinstance(k, torch.Tensor) else k): v for k, v in self.state.items()}
        return {"state": state, "param_groups": [packed]}

    def load_state_dict(self, state_dict: dict[str, Any]) -> None:
        """``torch.optim.Optimizer.load_state_dict``: the saved group's options (the
        learning rate too) and state, its tensors cast to the parameters' dtype as torch
        casts them; raises ValueError where torch does."""
        saved_groups = deepcopy(state_dict["param_groups"])
        if len(saved_groups) != 1:
            raise ValueError("loaded state dict has a different number of parameter groups")
        params = self.param_groups[0]["params"]
        if len(saved_groups[0]["params"]) != len(params):
            raise ValueError("loaded state dict contains a parameter group "
                             "that doesn't match the size of optimizer's group")
        id_map = dict(zip(saved_groups[0]["params"], params))
        fused = saved_groups[0].get("fused", False)
        capturable = saved_groups[0].get("capturable", False)

        def cast(param: torch.Tensor, value: Any, key: Any = None) -> Any:
            if isinstance(value, torch.Tensor):
                if key == "step":
                    return value.to(dtype=torch.float32, device=param.device) if (fused or capturable) else value
                if param.is_floating_point():
                    return value.to(dtype=param.dtype, device=param.device)
                return value.to(device=param.device)
            if isinstance(value, dict):
                return {k: cast(param, v, k) for k, v in value.items()}
            if isinstance(value, Iterable) and not isinstance(value, str):
                return type(value)(cast(param, v) for v in value)
            return value

        state: defaultdict[Any, dict] = defaultdict(dict)
        for k, v in state_dict["state"].items():
            if k in id_map:
                state[id_map[k]] = cast(id_map[k], v)
            else:
                state[k] = v
        group = saved_groups[0]
        group["params"] = params
        for k, v in (("amsgrad", False), ("maximize", False), ("foreach", None), ("capturable", False),
                     ("differentiable", False), ("decoupled_weight_decay", False), ("fused", None)):
            group.setdefault(k, v)
        for p in params:
            s = state.get(p, [])
            if len(s) != 0 and not torch.is_tensor(s["step"]):
                s["step"] = (torch.tensor(float(s["step"]), dtype=torch.float32, device=p.device)
                             if group["capturable"] or group["fused"]
                             else torch.tensor(float(s["step"]), dtype=torch.get_default_dtype()))
        self.state, self.param_groups, self._lists = state, [group], None


def make_adam(params: Iterable[torch.Tensor], lr: float, *, fused: bool = False, foreach: bool = False) -> Any:
    """The agent's optimizer: :class:`Adam` on the pinned torch, ``torch.optim.Adam`` on any other
    (whose private kernels :class:`Adam` does not know)."""
    if _SAME_TORCH:
        return Adam(params, lr=lr, fused=fused or None, foreach=foreach or None)
    return torch.optim.Adam(params, lr=lr, fused=fused or None, foreach=foreach or None)


def adam_kernels(g: dict, params: list[torch.Tensor], grads: list[torch.Tensor], exp_avgs: list[torch.Tensor],
                 exp_avg_sqs: list[torch.Tensor], steps: list[torch.Tensor], counted: bool = False) -> None:
    """The kernels of one step of an optimizer whose parameter group is ``g`` (fused or
    foreach, as :func:`adam_step` checked) on these lists, as ``torch.optim.adam`` calls them.

    :func:`adam_step` passes the optimizer's own lists; a group of seeds
    (:mod:`zrob_imrl.agent.batched`) passes every seed's parameters (views into its stacked
    weights) with each seed's own optimizer state, so that one call steps them all.
    ``counted``: the step counters were already advanced by one (the group adds 1 to all
    of them at once); else this adds it, as torch does, before the kernels.
    """
    beta1, beta2 = g["betas"]
    lr, eps = g["lr"], g["eps"]
    with torch.no_grad():
        if g["fused"]:  # torch.optim.adam._fused_adam
            if not counted:
                torch._foreach_add_(steps, 1)
            torch._fused_adam_(params, grads, exp_avgs, exp_avg_sqs, [], steps,
                               amsgrad=False, lr=lr, beta1=beta1, beta2=beta2, weight_decay=g["weight_decay"],
                               eps=eps, maximize=False, grad_scale=None, found_inf=None)
            return
        # torch.optim.adam._multi_tensor_adam, CPU step counters, no weight decay
        if not counted:
            torch._foreach_add_(steps, _ONE, alpha=1.0)
        torch._foreach_lerp_(exp_avgs, grads, 1 - beta1)
        torch._foreach_mul_(exp_avg_sqs, beta2)
        torch._foreach_addcmul_(exp_avg_sqs, grads, grads, 1 - beta2)
        bias_correction1 = [1 - beta1 ** s.item() for s in steps]
        bias_correction2 = [1 - beta2 ** s.item() for s in steps]
        step_size = [(lr / bc) * -1 for bc in bias_correction1]
        bias_correction2_sqrt = [bc ** 0.5 for bc in bias_correction2]
        denom = torch._foreach_sqrt(exp_avg_sqs)
        torch._foreach_div_(denom, bias_correction2_sqrt)
        torch._foreach_add_(denom, eps)
        torch._foreach_addcdiv_(params, exp_avgs, denom, step_size)


def adam_state(opt: Any, p: torch.Tensor) -> dict:
    """``opt``'s state for ``p``, made as ``torch.optim.Adam`` makes it at its first step
    (step 0, zero moments) if it has none yet."""
    state = opt.state[p]
    if not state:
        g = opt.param_groups[0]
        state["step"] = (torch.zeros((), dtype=torch.float32) if g["fused"]
                         else torch.tensor(0.0, dtype=torch.get_default_dtype()))
        state["exp_avg"] = torch.zeros_like(p, memory_format=torch.preserve_format)
        state["exp_avg_sq"] = torch.zeros_like(p, memory_format=torch.preserve_format)
    return state


def plain(opt: Any) -> bool:
    """Whether :func:`adam_step` steps ``opt`` with its own kernels (else ``opt.step()``)."""
    return _plain(opt)


def zero_grad(params: list[torch.Tensor]) -> None:
    """``opt.zero_grad(set_to_none=True)`` for these parameters, without its profiler hook."""
    for p in params:
        p.grad = None


def set_grads(params: list[torch.Tensor], grads: list[torch.Tensor]) -> None:
    """``p.grad = g`` for each parameter: what autograd's gradient accumulation does for a
    parameter without a gradient, for gradients computed by hand (``agent/nets.py``)."""
    for p, g in zip(params, grads, strict=True):
        p.grad = g


__all__ = ["Adam", "adam_kernels", "adam_state", "adam_step", "make_adam", "plain", "set_grads", "zero_grad"]

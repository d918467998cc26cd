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
"""

from __future__ import annotations

import torch

_PLAIN = {"amsgrad": False, "maximize": False, "capturable": False, "differentiable": False,
          "decoupled_weight_decay": False}
_ONE = torch.tensor(1.0)  # what _multi_tensor_adam adds to CPU step counters (a fresh tensor(1.0) there)
#: the torch whose ``adam.py`` this copies (the project's pinned one); any other: ``opt.step()``
_SAME_TORCH = torch.__version__.split("+")[0].startswith("2.13.")


class _Lists:
    """The optimizer's state tensors in parameter order, for as long as its state is the same."""

    def __init__(self, opt: torch.optim.Adam, params: list[torch.Tensor]) -> None:
        self.state = opt.state
        states = [opt.state[p] for p in params]
        self.steps = [s["step"] for s in states]
        self.exp_avgs = [s["exp_avg"] for s in states]
        self.exp_avg_sqs = [s["exp_avg_sq"] for s in states]
        self.ids = [id(s["step"]) for s in states]

    def fresh(self, opt: torch.optim.Adam, params: list[torch.Tensor]) -> bool:
        return self.state is opt.state and all(
            id(opt.state[p].get("step")) == i for p, i in zip(params, self.ids))


def _plain(opt: torch.optim.Adam) -> bool:
    if not _SAME_TORCH or len(opt.param_groups) != 1:
        return False
    g = opt.param_groups[0]
    return (all(bool(g.get(k, v)) == v for k, v in _PLAIN.items()) and g["weight_decay"] == 0
            and (g["fused"] or g["foreach"]) and not isinstance(g["lr"], torch.Tensor)
            and not any(isinstance(b, torch.Tensor) for b in g["betas"])
            and getattr(opt, "grad_scale", None) is None and getattr(opt, "found_inf", None) is None)


def adam_step(opt: torch.optim.Adam) -> None:
    """One step of ``opt``, bit-identical to ``opt.step()`` (see the module docstring)."""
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


def adam_state(opt: torch.optim.Adam, p: torch.Tensor) -> dict:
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


def plain(opt: torch.optim.Adam) -> bool:
    """Whether :func:`adam_step` steps ``opt`` with its own kernels (else ``opt.step()``)."""
    return _plain(opt)


def zero_grad(params: list[torch.Tensor]) -> None:
    """``opt.zero_grad(set_to_none=True)`` for these parameters, without its profiler hook."""
    for p in params:
        p.grad = None


__all__ = ["adam_kernels", "adam_state", "adam_step", "plain", "zero_grad"]

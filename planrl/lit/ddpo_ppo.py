"""The PPO-clip update of :class:`planrl.lit.ddpo.DDPOModule`: minibatches, timestep choice, KL control."""

from __future__ import annotations

import torch

from planrl.errors import ConfigError
from planrl.lit.ddpo_update import ppo_clip_loss, step_weights, trained_steps


class PPOUpdateMixin:
    """``update(batch, chain, adv)`` for a module with ``net``, ``hparams`` and a manual optimiser.

    The rollout is drawn in ``num_minibatches`` slices and each slice is re-scored with exactly the
    rollout's tensor shapes, so the first minibatch's ratio is exactly 1; the later minibatches see a
    policy that earlier optimiser steps moved, which is where PPO's clip starts to act.
    """

    def minibatch_slices(self, batch_size: int) -> list[slice]:
        m = int(self.hparams.num_minibatches)
        if batch_size % m:
            raise ConfigError(
                f"num_minibatches={m} does not divide the rollout of {batch_size} plans "
                "(data.batch_size × group_size per process)"
            )
        size = batch_size // m
        return [slice(i * size, (i + 1) * size) for i in range(m)]

    def update(self, batch, chain, adv: torch.Tensor) -> dict[str, float]:
        """PPO-clip over the stored denoising steps, one optimiser step per minibatch and inner epoch."""
        opt = self.optimizers()
        hp = self.hparams
        k, b = chain.log_probs.shape
        gen = torch.Generator(device=self.device).manual_seed(
            int(self._rollout_generator().initial_seed()) + 1
        )
        candidate = chain.timesteps >= int(hp.t_min)
        std = self.rollout_scheduler.step_std(chain.timesteps)
        weights = torch.zeros(k, device=std.device)  # per chain index; 0 where never trained
        weights[candidate] = step_weights(std[candidate], hp.step_weighting)
        loss_sum, n_terms, opt_steps, stopped = 0.0, 0, 0, False
        first_ratio_error, kl_seen, self.minibatch_ratio_errors = None, [], []
        for _ in range(int(hp.inner_epochs)):
            picks = trained_steps(
                chain.timesteps, b, float(hp.timestep_fraction), t_min=int(hp.t_min),
                per_sample=bool(hp.per_sample_timesteps), generator=gen,
            )  # fmt: skip
            n_train = picks.shape[0]
            for rows in self.minibatch_slices(b):
                opt.zero_grad()
                sub = {key: value[rows] for key, value in batch.items()}
                cols = torch.arange(rows.start, rows.stop, device=picks.device)
                kl_terms = []
                for chunk in torch.arange(n_train).split(int(hp.timestep_chunk)):
                    context = self.net.encode(sub, self.forecast_of(sub))
                    chunk_loss = 0.0
                    for j in chunk.tolist():
                        idx = picks[j, rows]
                        logp = self.net.step_log_prob(
                            context,
                            chain.latents[idx, cols],
                            chain.timesteps[idx],
                            chain.latents[idx + 1, cols],
                            scheduler=self.rollout_scheduler,
                        )
                        old = chain.log_probs[idx, cols]
                        loss, ratio = ppo_clip_loss(logp, old, adv[rows], float(hp.clip_range), weights[idx])
                        if not kl_terms:  # this minibatch's first scored step
                            self.minibatch_ratio_errors.append(float((ratio.detach() - 1).abs().max()))
                            if first_ratio_error is None:  # before any update
                                first_ratio_error = self.minibatch_ratio_errors[0]
                        kl_terms.append(float(0.5 * ((logp.detach() - old) ** 2).mean()))
                        chunk_loss = chunk_loss + loss
                    self.manual_backward(chunk_loss / n_train)
                    loss_sum += float(chunk_loss.detach())
                    n_terms += len(chunk)
                chain_kl = k * sum(kl_terms) / len(kl_terms)  # this minibatch, before its own step
                kl_seen.append(chain_kl)
                if hp.kl_stop is not None and chain_kl > float(hp.kl_stop):
                    stopped = True
                    break
                self.clip_gradients(
                    opt, gradient_clip_val=float(hp.max_grad_norm), gradient_clip_algorithm="norm"
                )
                opt.step()
                opt_steps += 1
            if stopped:
                break
        self.first_ratio_error = first_ratio_error
        shift = self._policy_shift(batch, chain, gen)
        self._adapt_lr(shift["chain_kl"])
        return {
            "loss": loss_sum / max(n_terms, 1),
            "first_ratio_error": first_ratio_error,
            "opt_steps": float(opt_steps),
            "kl_stopped": float(stopped),
            "chain_kl_before_last_step": kl_seen[-1],
            "lr": float(opt.param_groups[0]["lr"]),
            **shift,
        }

    def _adapt_lr(self, chain_kl: float) -> None:
        """PPO's adaptive rule on the summed-chain KL: ×1/1.5 above 2·target, ×1.5 below target/2."""
        target = self.hparams.kl_target
        if target is None:
            return
        lr0 = float(self.hparams.lr)
        for group in self.optimizers().param_groups:
            if chain_kl > 2 * target:
                group["lr"] = max(group["lr"] / 1.5, lr0 / 10)
            elif chain_kl < target / 2:
                group["lr"] = min(group["lr"] * 1.5, lr0 * 10)

    @torch.no_grad()
    def _policy_shift(self, batch, chain, gen: torch.Generator, n_steps: int = 8) -> dict[str, float]:
        """approx KL (per step and summed over the chain) and clip fraction of the *updated* policy.

        Measured after the update on a few stored steps: before it, both are 0 by construction.
        """
        k = chain.log_probs.shape[0]
        picks = torch.randperm(k, generator=gen, device=self.device)[: min(n_steps, k)].tolist()
        context = self.net.encode(batch, self.forecast_of(batch))
        kl = clip = 0.0
        for i in picks:
            logp = self.net.step_log_prob(
                context,
                chain.latents[i],
                int(chain.timesteps[i]),
                chain.latents[i + 1],
                scheduler=self.rollout_scheduler,
            )
            diff = logp - chain.log_probs[i]
            kl += float(0.5 * (diff**2).mean())
            clip += float(((diff.exp() - 1).abs() > self.hparams.clip_range).float().mean())
        approx_kl = kl / len(picks)
        return {"approx_kl": approx_kl, "chain_kl": k * approx_kl, "clipfrac": clip / len(picks)}

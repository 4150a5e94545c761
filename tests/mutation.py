# ruff: noqa: E501  (rows quote exact lines of the code)
"""`make mutation`: plant realistic one-line bugs, one at a time, in a copy of the tree, and
check that the tests meant to catch each one fail. Prints the score.

    python tests/mutation.py              # every mutation (~10-20 min on 2 cores)
    python tests/mutation.py -k cfg       # those whose name contains "cfg"
    python tests/mutation.py --list

Each mutation replaces one exact text (it must occur once) in one file; a mutation whose text
is gone is reported as stale, so the list keeps up with the code. Add a row with every new
component.
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import NamedTuple

ROOT = Path(__file__).resolve().parents[1]


class Mutation(NamedTuple):
    name: str
    path: str
    old: str
    new: str
    tests: str  # pytest arguments, space-separated


A = "srcp_sb3/srcp/srcp.py"
CP = "srcp_sb3/common/consistency_policy.py"
EV = "srcp_sb3/evaluation.py"
EX = "srcp_sb3/exploration/functional.py"
AC = "srcp_sb3/srcp/components/actors.py"
OB = "srcp_sb3/srcp/components/encoder_objectives.py"
RP = "srcp_sb3/srcp/components/representations.py"
BF = "srcp_sb3/srcp/components/basic_features.py"
MUTATIONS = [
    # --- the four examples the issue found surviving -------------------------------------
    Mutation("saliency_quantile default 0.9 -> 0.5", OB,
             "    saliency_quantile: float = SALIENCY_QUANTILE\n",
             "    saliency_quantile: float = 0.5\n", "tests/sb3/test_wiring.py"),
    Mutation("cfg_omega not passed to the actor loss", AC,
             "omega=c.cfg_omega, generator=generator, cfg_mix=self._mix,",
             "omega=3.0, generator=generator, cfg_mix=self._mix,", "tests/sb3/test_wiring.py"),
    Mutation("unconditional CL term uses the permuted skill", CP,
             "        cond=cond.cat(null_cond),\n", "        cond=cond.cat(perm_cond),\n",
             "tests/sb3/test_consistency_policy.py"),
    Mutation("reward cache written in place", "srcp_gym/datasets/relabel.py",
             'with atomic_path(path) as tmp, open(tmp, "wb") as f:',
             'with open(path, "wb") as f:', "tests/sb3/test_atomic_writes.py"),
    # --- the algorithm's wiring -------------------------------------------------------------
    Mutation("lambda_cond ignored", AC, "lambda_cond=c.lambda_cond,", "lambda_cond=0.2,",
             "tests/sb3/test_wiring.py"),
    Mutation("saliency_beta ignored", OB, "beta=c.saliency_beta,", "beta=0.5,",
             "tests/sb3/test_wiring.py"),
    Mutation("dataset discount dropped", RP,
             "return step.discount if self.config.use_dataset_discount else None",
             "return None", "tests/sb3/test_wiring.py"),
    Mutation("phi_tau ignored", BF, "self.soft_update_targets(self.target_tau)",
             "self.soft_update_targets(0.005)", "tests/sb3/test_wiring.py"),
    Mutation("phi reads the raw encoding despite phi_input_norm", BF,
             "return HilbertFeatures.forward(self, self.phi_input(h))",
             "return HilbertFeatures.forward(self, h)", "tests/sb3/test_basic_features.py"),
    Mutation("float64 logs rounded to float32", A, "logs[k].detach().to(wide)",
             "logs[k].detach().float()", "tests/sb3/test_dtype.py"),
    Mutation("phi targets never move inside the loss", BF, "if self.targets_in_loss:",
             "if False:", "tests/sb3/test_basic_features.py"),
    Mutation("a file from before the target timing resumes with today's", A,
             "flat.setdefault(key, value)", "pass", "tests/sb3/test_release_models.py"),
    Mutation("psi target soft update skipped", RP,
             "soft_update(self.forward_map_target, self.forward_map, self.config.tau)\n"
             "        self.features.update_targets()", "self.features.update_targets()",
             "tests/sb3/test_wiring.py"),
    Mutation("mix_ratio ignored", RP,
             "return mix_skills_from_features(z, feats, self.mix_ratio, generator)",
             "return mix_skills_from_features(z, feats, 0.5, generator)",
             "tests/sb3/test_wiring.py"),
    Mutation("FB B sees s' with encoder gradient", RP,
             'b_next = self.backward_map(step.h["next"])',
             'b_next = self.backward_map(step.h["obs"])', "tests/sb3/test_fidelity.py"),
    Mutation("FB mixes skills of next states", RP, 'skill_view = "obs"  # fb_ddpg.py',
             'skill_view = "next"  # fb_ddpg.py', "tests/sb3/test_fidelity.py"),
    Mutation("srcp_cheetah goal not detached", RP,
             "if self.uses_goal and not detach else", "if self.uses_goal else",
             "tests/sb3/test_fidelity.py"),
    Mutation("SF-LAP drops its orthonormality term", "srcp_sb3/common/basic_features.py",
             "return (phi - next_phi).pow(2).mean() + orthonormality_loss(phi)",
             "return (phi - next_phi).pow(2).mean()",
             "tests/sb3/test_basic_features.py"),
    Mutation("TACO key carries gradient", "srcp_sb3/common/temporal_contrastive.py",
             "detach_key: bool = True", "detach_key: bool = False",
             "tests/sb3/test_temporal_contrastive.py"),
    Mutation("diffusion sampler skips the Euler step", "srcp_sb3/common/diffusion_policy.py",
             "x = d if k == n_steps - 1 else euler_step(x, d, sigmas[k], sigmas[k + 1])",
             "x = d", "tests/sb3/test_components.py -k 'diffusion or euler'"),
    Mutation("the objective's encoder step is not deferred for SR", A,
             "self._update(objective.loss_name, loss, [] if deferred else encoder_opt, batch,",
             "self._update(objective.loss_name, loss, encoder_opt, batch,",
             "tests/sb3/test_components.py -k encoder_steps_once"),
    Mutation("HILP baseline filters rewards", A,
             "reward_quantile = None if baseline else REWARD_QUANTILE",
             "reward_quantile = REWARD_QUANTILE", "tests/sb3/test_fidelity.py"),
    Mutation("DDPG evaluated with its training noise", "srcp_sb3/common/ddpg_actor.py",
             "eval_deterministic: ClassVar[bool] = True",
             "eval_deterministic: ClassVar[bool] = False", "tests/sb3/test_fidelity.py"),
    # --- components -------------------------------------------------------------------------
    Mutation("CFG clamps each branch (paper text) by default", CP,
             '                mix: str = "raw") -> Tensor:\n    """Guided action',
             '                mix: str = "clamped") -> Tensor:\n    """Guided action',
             "tests/sb3/test_consistency_policy.py"),
    Mutation("CFG mixes the wrong way round", CP,
             "return (g_uncond + omega * (g_cond - g_uncond)).clamp(-1.0, 1.0)",
             "return (g_cond + omega * (g_uncond - g_cond)).clamp(-1.0, 1.0)",
             "tests/sb3/test_consistency_policy.py"),
    Mutation("consistency target not stop-gradient", CP,
             "    with torch.no_grad():\n        target_cond",
             "    if True:\n        target_cond", "tests/sb3/test_consistency_policy.py"),
    Mutation("Karras weight uses sigma^-1", CP, "return sigma.pow(-2) + sigma_data**-2",
             "return sigma.pow(-1) + sigma_data**-2", "tests/sb3/test_consistency_policy.py"),
    Mutation("c_skip without sigma_min", CP,
             "c_skip = sigma_data**2 / ((sigma - sigma_min) ** 2 + sigma_data**2)",
             "c_skip = sigma_data**2 / (sigma**2 + sigma_data**2)",
             "tests/sb3/test_consistency_policy.py"),
    Mutation("saliency threshold over the whole stack", "srcp_sb3/common/saliency.py",
             "    keep = score >= _upper_quantile(score, quantile)\n",
             "    keep = score >= _upper_quantile(score.reshape(b, 1, -1), quantile)\n",
             "tests/sb3/test_saliency.py"),
    Mutation("skill inference filter keeps the bottom rows", "srcp_sb3/common/skills.py",
             "keep = r >= torch.quantile(r, quantile)", "keep = r <= torch.quantile(r, quantile)",
             "tests/sb3/test_skills.py"),
    Mutation("HILP skills not normalised", "srcp_sb3/common/skills.py",
             "return normalize_skill(phi @ torch.linalg.pinv(cov))",
             "return phi @ torch.linalg.pinv(cov)", "tests/sb3/test_skills.py"),
    Mutation("fast Mish is softplus", "srcp_sb3/common/torch_utils.py",
             "return x * torch.tanh(torch.nn.functional.softplus(x))",
             "return torch.nn.functional.softplus(x)", "tests/sb3/test_consistency_policy.py"),
    Mutation("mixed precision keeps LayerNorm in bf16", "srcp_sb3/common/precision.py",
             "handles.append(module.register_forward_pre_hook(_inputs_to_float))", "pass",
             "tests/sb3/test_precision.py"),
    # --- evaluation ---------------------------------------------------------------------------
    Mutation("every task gets the first task's seed", EV,
             "seed=seed + 1000 * k + ROUND_SEED_STRIDE * r, n_envs=n_envs,",
             "seed=seed, n_envs=n_envs,", "tests/sb3/test_evaluation.py"),
    Mutation("rounds reuse one skill", EV,
             "                z = infer_task_skill(model, dataset, task, n_inference, rng)\n",
             "                z = infer_task_skill(model, dataset, task, n_inference,\n"
             "                                     np.random.default_rng(seed))\n",
             "tests/sb3/test_fidelity.py"),
    Mutation("evaluation ignores the actor's mode", EV,
             'return bool(getattr(model, "eval_deterministic", False))', "return False",
             "tests/sb3/test_fidelity.py"),
    Mutation("goal from the dataset's lowest reward", EV, "best = int(np.argmax(rewards))",
             "best = int(np.argmin(rewards))", "tests/sb3/test_fidelity.py"),
    Mutation("per-episode goal skill recomputed every step", EV,
             'if skill_fn is not None and (skill_update == "per_step" or fresh.any()):',
             "if skill_fn is not None:", "tests/sb3/test_fidelity.py"),
    Mutation("results of other settings share a file", EV,
             'return f"{self.method}_{self.domain}_{self.dataset}_seed{self.seed}_{self.tag}.json"',
             'return f"{self.method}_{self.domain}_{self.dataset}_seed{self.seed}.json"',
             "tests/sb3/test_cli.py -k keep_earlier"),
    Mutation("an evaluation draws the caller's random stream", EV,
             "    with seeded_global_stream(seed):\n", "    if True:\n",
             "tests/sb3/test_evaluation.py -k function_of_its_seed"),
    Mutation("the table pools two budgets as seeds", EV,
             'return r.estimand, r.obs_type, f"{steps} steps" if known else ""',
             'return r.estimand, r.obs_type, ""',
             "tests/sb3/test_evaluation.py -k observations_and_budgets"),
    Mutation("an earlier model's tasks merge into the new model's file", "srcp_sb3/runs.py",
             "        older = None\n    if older is not None:",
             "    if older is not None:", "tests/sb3/test_cli.py -k trained_on_keeps"),
    # --- data and runs -----------------------------------------------------------------------
    Mutation("widths from the first file again", "srcp_gym/datasets/exorl.py",
             "            if domain is not None:\n                shapes = {",
             "            if False:\n                shapes = {",
             "tests/environments/test_datasets.py -k 'domain or widths'"),
    Mutation("NaN physics accepted", "srcp_gym/datasets/exorl.py",
             "and not np.isfinite(value).all():", "and False:",
             "tests/environments/test_datasets.py -k nan"),
    Mutation("resume below the steps done is allowed", "srcp_sb3/runs.py",
             "        if cfg.steps < done:", "        if False:",
             "tests/sb3/test_cli_errors.py -k newer"),
    Mutation("a failed fresh run leaves its config.json", "srcp_sb3/runs.py",
             "                    for name in _FRESH_RUN_FILES:\n"
             "                        (run / name).unlink(missing_ok=True)\n",
             "                    pass\n", "tests/sb3/test_cli_errors.py -k fails_at_step_one"),
    Mutation("model domain not checked on load", A,
             "        model._record_env_identity(identity.local_env(model.env))\n", "",
             "tests/sb3/test_reliability.py"),
    Mutation("predict accepts floats for pixels", A,
             "        identity.check_observation(observation, self.observation_space)\n", "",
             "tests/sb3/test_reliability.py"),
    Mutation("prefetch saves the generator after the drawn-ahead batch", "srcp_sb3/srcp/offline.py",
             "        rewound = self._prefetcher.rewound() if self._prefetcher is not None else None",
             "        rewound = None", "tests/sb3/test_srcp.py -k drawn_ahead"),
    Mutation("atomic writes leave the temporary on failure", "srcp_gym/atomic.py",
             "        tmp.unlink(missing_ok=True)", "        pass",
             "tests/sb3/test_atomic_writes.py"),
    # --- exploration agents, coverage, aggregates, compile, Ray render ------------------------
    Mutation("RND reward ignores the running std", EX,
             "    return scale * error / (error_var.sqrt() + 1e-8)", "    return scale * error",
             "tests/sb3/test_exploration.py -k rnd"),
    Mutation("particle reward drops the log", EX,
             "    return th.log1p(d.mean(1, keepdim=True))", "    return d.mean(1, keepdim=True)",
             "tests/sb3/test_exploration.py -k particle"),
    Mutation("Sinkhorn skips the column normalisation", EX,
             "        q = q * (c / q.sum(0)).unsqueeze(0)\n", "",
             "tests/sb3/test_exploration.py -k sinkhorn"),
    Mutation("DIAYN forgets the prior", EX,
             "    return log_q - math.log(1.0 / skill.shape[1])", "    return log_q",
             "tests/sb3/test_exploration.py -k diayn"),
    Mutation("n-step discount not raised to n", "srcp_sb3/exploration/common.py",
             "            discounts[alive] *= self.gamma", "            discounts[alive] *= 1.0",
             "tests/sb3/test_exploration.py -k nstep"),
    Mutation("coverage counts points twice", "srcp_gym/datasets/coverage.py",
             "    np.add.at(grid, (ix, iy), 1)", "    np.add.at(grid, (ix, iy), 2)",
             "tests/environments/test_coverage.py"),
    Mutation("scores not normalised by the maximum return", "srcp_sb3/statistics.py",
             "per[k][i] / max_returns[k]", "per[k][i]", "tests/sb3/test_statistics_rliable.py"),
    Mutation("compile skips the encoder", "srcp_sb3/srcp/srcp.py",
             "            compile_networks(self.policy, options, (self.policy.encoder,))",
             "            compile_networks(self.policy, options)",
             "tests/sb3/test_compile.py -k equals_eager"),
    # --- the float64 preset regression (issue 23): one-line loss changes it must see -------
    Mutation("FB TD term weighted 1.0 instead of 0.5", "srcp_sb3/common/forward_backward.py",
             "        loss = loss + 0.5 * mean_offdiag((m - target).pow(2)) - m.diagonal().mean()",
             "        loss = loss + 1.0 * mean_offdiag((m - target).pow(2)) - m.diagonal().mean()",
             "tests/sb3/test_preset_regression.py -k fb"),
    Mutation("saliency terms weighted 0.6 instead of 0.5", "srcp_sb3/common/dynamics.py",
             "    loss = fwd + inv + beta * (fwd_m + inv_m)",
             "    loss = fwd + inv + 0.6 * (fwd_m + inv_m)",
             "tests/sb3/test_preset_regression.py -k srcp-pixels"),
    Mutation("HILP value floor 1e-6 -> 1e-5", "srcp_sb3/common/hilbert.py",
             "    return -sq.clamp(min=1e-6).sqrt()", "    return -sq.clamp(min=1e-5).sqrt()",
             "tests/sb3/test_preset_regression.py -k hilp"),
    Mutation("Ray render writes every episode at offset 0", "srcp_gym/datasets/frames.py",
             "            _write_frames(fd, data_offset, 3 * size * size, job[1], frames)",
             "            _write_frames(fd, data_offset, 3 * size * size, 0, frames)",
             "tests/environments/test_datasets_render.py -k ray"),
    # --- the component configs: one home per setting ------------------------------------------
    Mutation("settings given at load are not adopted", A,
             "        if flat:\n            self.components = self.components.replace(**flat)\n",
             "", "tests/sb3/test_configs.py"),
    Mutation("the spec drops the components' settings", "srcp_sb3/srcp/components/spec.py",
             "getattr(self, where), **{k: v for k, v in changes.items() if SETTINGS[k] == where})",
             "getattr(self, where))",
             "tests/sb3/test_configs.py"),
    # --- wiring beyond the algorithm: each public path calls its pure function ----------
    Mutation('RND reward ignores rnd_scale', 'srcp_sb3/exploration/rnd.py',
             'reward = fn.rnd_reward(error, var, self.rnd_scale)',
             'reward = fn.rnd_reward(error, var)',
             'tests/sb3/test_wiring_paths.py -k rnd'),
    Mutation('APT reward on the next state', 'srcp_sb3/exploration/apt.py',
             'reward = m.pbe(m.trunk(batch.observations))',
             'reward = m.pbe(m.trunk(batch.next_observations))',
             'tests/sb3/test_wiring_paths.py -k apt'),
    Mutation('Proto reward ignores topk', 'srcp_sb3/exploration/proto.py',
             'reward = fn.queue_knn_reward(z, m.queue, self.topk)',
             'reward = fn.queue_knn_reward(z, m.queue, 1)',
             'tests/sb3/test_wiring_paths.py -k proto'),
    Mutation('ICM reward ignores icm_scale', 'srcp_sb3/exploration/icm.py',
             'reward = fn.icm_reward(fwd, self.icm_scale)',
             'reward = fn.icm_reward(fwd)',
             'tests/sb3/test_wiring_paths.py -k icm'),
    Mutation('Disagreement reward from the pre-update ensemble', 'srcp_sb3/exploration/disagreement.py',
             'reward = fn.ensemble_disagreement(m(batch.observations, batch.actions))',
             'reward = fn.ensemble_disagreement(preds.detach())',
             'tests/sb3/test_wiring_paths.py -k disagreement'),
    Mutation('DIAYN reward ignores diayn_scale', 'srcp_sb3/exploration/diayn.py',
             'reward = fn.diayn_reward(m.net(next_obs), skill) * self.diayn_scale',
             'reward = fn.diayn_reward(m.net(next_obs), skill)',
             'tests/sb3/test_wiring_paths.py -k diayn'),
    Mutation('APS reward drops the particle entropy', 'srcp_sb3/exploration/aps.py',
             'return entropy + sf, {',
             'return sf, {',
             'tests/sb3/test_wiring_paths.py -k aps'),
    Mutation('SMM reward ignores its entropy coefficients', 'srcp_sb3/exploration/smm.py',
             'self.latent_ent_coef, self.latent_cond_ent_coef)',
             '1.0, 1.0)',
             'tests/sb3/test_wiring_paths.py -k smm'),
    Mutation('particle reward not over the running mean distance', 'srcp_sb3/exploration/common.py',
             'return fn.particle_reward(dists, self.avg, self.clip, scale)',
             'return fn.particle_reward(dists, self.avg, self.clip)',
             'tests/sb3/test_wiring_paths.py -k apt'),
    Mutation('collect builds the agent without its options', 'srcp_sb3/exploration/collect.py',
             'return cls("MlpPolicy", env, seed=int(seed), **dict(options))',
             'return cls("MlpPolicy", env, seed=int(seed))',
             'tests/sb3/test_wiring_paths.py -k rnd'),
    Mutation('IQM column is the mean', 'srcp_sb3/statistics.py',
             'return np.array([metrics.aggregate_iqm(x), metrics.aggregate_mean(x),',
             'return np.array([metrics.aggregate_mean(x), metrics.aggregate_mean(x),',
             'tests/sb3/test_wiring_paths.py -k report'),
    Mutation('P(reference > method) the wrong way round', 'srcp_sb3/statistics.py',
             'p = metrics.probability_of_improvement(scores[reference], s)',
             'p = metrics.probability_of_improvement(s, scores[reference])',
             'tests/sb3/test_wiring_paths.py -k report'),
    Mutation('report intervals drawn from an unseeded global RNG', 'srcp_sb3/statistics.py',
             '    np.random.seed(seed)\n', '',
             'tests/sb3/test_wiring_paths.py -k reproducible'),
    Mutation('report aggregates include distracted evaluations', 'srcp_sb3/report.py',
             'lines += aggregate_section(table, out, lengths)',
             'lines += aggregate_section(aggregate(results), out, lengths)',
             'tests/sb3/test_wiring_paths.py -k report'),
    Mutation('report aggregates without the srcp reference', 'srcp_sb3/report.py',
             'reference = "srcp" if "srcp" in scores else None',
             'reference = None',
             'tests/sb3/test_wiring_paths.py -k report'),
    Mutation('resumed sweep skips any cell with a marker', 'srcp_sb3/sweep.py',
             'if is_done(s.folder, s.cell.config, spec.eval):',
             'if read_marker(s.folder):',
             'tests/sb3/test_wiring_paths.py -k sweep'),
    Mutation('probe ignores --lr', 'srcp_sb3/analysis/probe.py',
             'iterations=iterations, lr=lr, eval_every=eval_every, seed=seed)',
             'iterations=iterations, lr=1e-2, eval_every=eval_every, seed=seed)',
             'tests/sb3/test_wiring_paths.py -k probe_run'),
    Mutation('value Spearman taken on the predicted rewards', 'srcp_sb3/analysis/value.py',
             '"spearman_value": spearman(returns, [t["pred_value"] for t in trajectories]),',
             '"spearman_value": spearman(returns, [t["pred_reward"] for t in trajectories]),',
             'tests/sb3/test_wiring_paths.py -k value_analysis'),
    Mutation('budget not passed to the evaluation', 'srcp_sb3/analysis/budget.py',
             'path = evaluate_run(run, tasks=tasks, n_inference=b, protocol="reward", **eval_kwargs)',
             'path = evaluate_run(run, tasks=tasks, n_inference=100, protocol="reward", **eval_kwargs)',
             'tests/sb3/test_wiring_paths.py -k budget_study'),
    Mutation('download ignores --episodes', 'srcp_gym/datasets/download.py',
             'listing, extracted, kept = unpack(archive, buffer, episodes, progress=progress)',
             'listing, extracted, kept = unpack(archive, buffer, None, progress=progress)',
             'tests/environments/test_download.py -k first_n'),
    Mutation('download skips the known checksum', 'srcp_gym/datasets/download.py',
             'sha256=SHA256.get((domain, algo))',
             'sha256=None',
             'tests/environments/test_download.py -k checksum'),
    Mutation('Minari export shifts the actions by one', 'srcp_gym/datasets/minari_io.py',
             'actions=ep["action"][1:].astype(np.float32),',
             'actions=ep["action"][:-1].astype(np.float32),',
             'tests/environments/test_wiring_data.py -k minari'),
    Mutation('Minari export writes zero rewards where none are stored', 'srcp_gym/datasets/minari_io.py',
             'rewards = _episode_rewards(domain_obj, ep["physics"], ep["action"])',
             'rewards = {t: np.zeros(n, np.float32) for t in cls.tasks}',
             'tests/environments/test_wiring_data.py -k minari'),
    Mutation('coverage ignores bins', 'srcp_gym/datasets/coverage.py',
             'grid = coverage_grid(dataset_points(buffer, domain), spec_for(domain).ranges, bins)',
             'grid = coverage_grid(dataset_points(buffer, domain), spec_for(domain).ranges)',
             'tests/environments/test_wiring_data.py -k coverage'),
    Mutation('coverage skips the reset states', 'srcp_gym/datasets/coverage.py',
             'return np.concatenate([o[:, cols] for o in obs])',
             'return np.concatenate([o[1:, cols] for o in obs])',
             'tests/environments/test_wiring_data.py -k coverage'),
    Mutation('every coverage heatmap titled with the first share', 'srcp_gym/datasets/coverage.py',
             'ax.set_title(f"{name}: {visited_share(grid):.1%}", fontsize=9)',
             'ax.set_title(f"{name}: {visited_share(grids[next(iter(grids))]):.1%}", fontsize=9)',
             'tests/environments/test_wiring_data.py -k coverage'),
    Mutation('relabel reads the state before the action', 'srcp_gym/datasets/relabel.py',
             'domain.set_state(physics[i])',
             'domain.set_state(physics[i - 1])',
             'tests/environments/test_wiring_data.py -k relabel'),
    Mutation('render worker draws every frame from the first state', 'srcp_gym/datasets/frames.py',
             '        domain.set_state(state)\n        out[i] = renderer.render(domain.physics)',
             '        domain.set_state(physics[0])\n        out[i] = renderer.render(domain.physics)',
             'tests/environments/test_datasets_render.py -k equal_the_env'),
    Mutation('a stale frame store (another domain model) is used', 'srcp_gym/datasets/frames.py',
             '    if recorded == current:\n        return None\n',
             '    if True:\n        return None\n',
             'tests/environments/test_datasets_render.py -k another_model'),
    Mutation('colour distraction leaves the textures', 'srcp_gym/distractions.py',
             'model.tex_data[adr:adr + data.size] = data',
             'pass',
             'tests/environments/test_wiring_data.py -k colour'),
    Mutation('video distraction stuck on its first frame', 'srcp_gym/distractions.py',
             'out[mask] = self.frames[t % len(self.frames)][mask]',
             'out[mask] = self.frames[0][mask]',
             'tests/environments/test_wiring_data.py -k video'),
    Mutation("distraction draws from the env's RNG", 'srcp_gym/env.py',
             'self._start_distraction(np.random.default_rng((episode_seed, 0xD15)))',
             'self._start_distraction(self.np_random)',
             'tests/environments/test_wiring_data.py -k colour'),
    # --- what users rely on: flags over --config, seeds, our statistics against rliable's ---
    Mutation("a --config key beats the flag given", "srcp_sb3/cli/config.py",
             "return argparse.Namespace(**{**vars(parser.parse_args(argv)), **given})",
             "return argparse.Namespace(**{**vars(parser.parse_args(argv)), **values})",
             "tests/sb3/test_cli_config.py"),
    Mutation("an append flag adds to the config's list", "srcp_sb3/cli/config.py",
             "command.set_defaults(**dict.fromkeys(values))", "command.set_defaults(**values)",
             "tests/sb3/test_cli_config.py"),
    Mutation("infer_skill ignores its seed", "srcp_sb3/srcp/skills.py",
             "rng = np.random.default_rng(self.seed if seed is None else seed)",
             "rng = np.random.default_rng(0)", "tests/sb3/test_skills.py -k seed"),
    Mutation("our P(improvement) compares the wrong way", "srcp_sb3/statistics.py",
             "gt = (x[:, None, :] > y[None, :, :]).mean(axis=(0, 1))",
             "gt = (x[:, None, :] < y[None, :, :]).mean(axis=(0, 1))",
             "tests/sb3/test_statistics.py"),
    Mutation("bootstrap_ci ignores its seed", "srcp_sb3/statistics.py",
             "    rng = np.random.default_rng(seed)\n    means",
             "    rng = np.random.default_rng(0)\n    means", "tests/sb3/test_statistics.py"),
    Mutation("predict acts on observations that overflow to NaN", "srcp_sb3/srcp/identity.py",
             "            np.abs(arr).max() > OBS_LIMIT:", "            False:",
             "tests/sb3/test_properties.py -k refuses"),
]


def copy_tree(dst: Path) -> None:
    listing = subprocess.run(["git", "ls-files", "-z", "-co", "--exclude-standard"], cwd=ROOT,
                             capture_output=True, text=True, check=True).stdout
    for name in filter(None, listing.split("\0")):  # NUL-separated: names may hold spaces
        src = ROOT / name
        if src.is_file():
            (dst / name).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(src, dst / name)


def run_tests(tests: list[str], work: Path, python: str, timeout: int) -> int | None:
    """pytest's exit code for ``tests`` in ``work`` (None: timed out)."""
    try:
        return subprocess.run([python, "-m", "pytest", "-x", "-q", "-p", "no:cacheprovider",
                               *tests], cwd=work, capture_output=True, text=True,
                              timeout=timeout,
                              env={**os.environ, "PYTHONDONTWRITEBYTECODE": "1"}).returncode
    except subprocess.TimeoutExpired:
        return None


def verdict(code: int | None) -> str:
    """Only a failing test catches a mutation: pytest's exit 1. An interrupted run, an
    internal, usage or collection error (2-4), no tests collected (5) or a timeout says
    nothing about the mutation."""
    if code == 0:
        return "SURVIVED"
    if code == 1:
        return "caught"
    return "invalid (timeout)" if code is None else f"invalid (pytest exit {code})"


def run_one(m: Mutation, work: Path, python: str, timeout: int, tests: list[str],
            baseline: dict[tuple[str, ...], int | None]) -> tuple[str, float]:
    path = work / m.path
    original = path.read_text()
    if original.count(m.old) != 1:
        return "stale", 0.0
    key = tuple(tests)
    if key not in baseline:  # each selection once on the clean tree: it must pass
        baseline[key] = run_tests(tests, work, python, timeout)
    if baseline[key] != 0:
        return f"invalid (fails clean: {verdict(baseline[key])})", 0.0
    path.write_text(original.replace(m.old, m.new))
    t = time.perf_counter()
    try:
        status = verdict(run_tests(tests, work, python, timeout))
    finally:
        path.write_text(original)
    return status, time.perf_counter() - t


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("-k", default="", help="only mutations whose name contains this")
    ap.add_argument("--list", action="store_true")
    ap.add_argument("--full", action="store_true",
                    help="run the whole fast suite for each row, not the row's own tests")
    ap.add_argument("--timeout", type=int, default=600)
    args = ap.parse_args()
    chosen = [m for m in MUTATIONS if args.k.lower() in m.name.lower()]
    if args.list:
        for m in chosen:
            print(f"{m.name:55} {m.path}  [{m.tests}]")
        return 0
    import shlex

    results: list[str] = []
    with tempfile.TemporaryDirectory(prefix="srcp_mutation_") as tmp:
        work = Path(tmp)
        copy_tree(work)
        baseline: dict[tuple[str, ...], int | None] = {}
        for i, m in enumerate(chosen, 1):
            tests = [] if args.full else shlex.split(m.tests)
            status, secs = run_one(m, work, sys.executable, args.timeout, tests, baseline)
            results.append(status)
            print(f"[{i:2}/{len(chosen)}] {status:16} {secs:5.0f} s  {m.name}", flush=True)
    caught = results.count("caught")
    stale = results.count("stale")
    invalid = sum(r.startswith("invalid") for r in results)
    print(f"\nmutation score: {caught}/{len(chosen)} caught "
          f"({100 * caught / max(1, len(chosen)):.0f}%)"
          + (f"; {stale} stale (their text is gone: update the list)" if stale else "")
          + (f"; {invalid} invalid (see above)" if invalid else ""))
    return 0 if caught == len(chosen) else 1


if __name__ == "__main__":
    sys.exit(main())

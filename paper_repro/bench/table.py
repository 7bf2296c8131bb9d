"""The bench record as a printed table (``paper-repro bench`` prints it after writing the JSON)."""

from __future__ import annotations

from paper_repro.bench.inference import INFERENCE_MODES


def format_table(record: dict) -> str:
    lines = [
        *_machine_lines(record),
        *_inference_lines(record),
        *_inference_mode_lines(record),
        *_training_lines(record),
        *_pipeline_lines(record),
        *_train_variant_lines(record),
        *_renderer_lines(record),
        *_bf16_ate_lines(record),
    ]
    return "\n".join(lines)


def _machine_lines(record: dict) -> list[str]:
    """The machine, its compute peaks, memory bandwidth and oneDNN kernels."""
    m = record["machine"]
    lines = [
        f"machine: {m['cpu']}, {m['cores']} cores, {m['memory_gib']} GiB, TF {m['tensorflow']}, "
        f"GPUs: {', '.join(m['gpus']) or 'none'}"
    ]
    if m.get("cpu_flags") is not None:
        lines.append(f"cpu: {m.get('lscpu_model_name', m['cpu'])}; flags: {' '.join(m['cpu_flags']) or 'none of note'}")
    for dtype, r in record["matmul_peak"].items():
        lines.append(f"compute peak {dtype:9s} {r['gflops']:8.1f} GFLOP/s ({r.get('probe', 'matmul')})")
    if record.get("memory_bandwidth"):
        bw = record["memory_bandwidth"]
        lines.append(f"memory bandwidth {bw['gbs']:8.1f} GB/s ({bw['probe']})")
    if record.get("onednn"):
        o = record["onednn"]
        lines.append(f"oneDNN: {o.get('isa')}; bf16 kernels on AMX: {o.get('bf16_uses_amx')}")
    return lines


def _inference_lines(record: dict) -> list[str]:
    """The inference section: one row per profile, modality, policy and mode."""
    lines = []
    if record.get("inference"):
        lines.append("inference, batch 1, one step (frame pairs/s, fraction of the compute peak):")
    for r in record.get("inference", []):
        tag = f"{r.get('profile', 'paper'):5s} {r['modality']:5s} {r['policy']:14s} {r['mode']:5s}"
        if "error" in r:
            lines.append(f"  {tag}  error: {r['error'][:60]}")
        else:
            lines.append(
                f"  {tag} {r['frame_pairs_per_s']:9.2f}  "
                f"{r['fraction_of_peak']:6.1%}  ({r['gflop_per_pair']:.3g} GFLOP/pair)" + _limit_text(r)
            )
    return lines


def _inference_mode_lines(record: dict) -> list[str]:
    """The sections of :data:`INFERENCE_MODES` (windowed, streamed): their rows and choice."""
    lines = []
    for mode in INFERENCE_MODES:
        section = record.get(mode)
        if not section:
            continue
        lines.append(
            f"{mode}, {section['modality']} at {section['image'][0]}x{section['image'][1]}, batch 1, "
            f"{section['pairs_per_call']} pair(s) per call, weights cast once (frame pairs/s, fraction of the limit):"
        )
        for r in section["rows"]:
            tag = f"{r['dtype']:8s} {r['layout']} {r['variant']:5s}" + (" pipelined" if r.get("pipelined") else "")
            if "error" in r:
                lines.append(f"  {tag}  error: {r['error'][:60]}")
            else:
                lines.append(f"  {tag} {r['frame_pairs_per_s']:9.2f}" + _limit_text(r))
        if section.get("choice"):
            c = section["choice"]
            lines.append(
                f"  choice: {c['dtype']} {c['layout']} {c['variant']}" + (" pipelined" if c.get("pipelined") else "")
            )
    return lines


def _training_lines(record: dict) -> list[str]:
    """The training section: one optimizer step per modality."""
    lines = []
    if record.get("training"):
        lines.append("training, one optimizer step at the paper profile:")
    for r in record.get("training", []):
        if "error" in r:
            lines.append(f"  {r['modality']:5s} error: {r['error']}")
        else:
            lines.append(
                f"  {r['modality']:5s} {r['samples_per_s']:8.3f} samples/s  {r['median_s']:8.2f} s/step  "
                f"peak RSS {r['peak_rss_gib']:5.1f} GiB  {r.get('fraction_of_peak', float('nan')):6.1%} of peak"
            )
    return lines


def _pipeline_lines(record: dict) -> list[str]:
    """The input pipeline's warm and cold rates, against what training consumes."""
    p = record.get("input_pipeline")
    if not p:
        return []
    return [
        f"input pipeline (640x448, fused inputs): warm {p['paper_profile']['warm_samples_per_s']:.1f} samples/s, "
        f"cold decode {p['paper_profile']['cold_frames_per_s']:.1f} frames/s"
        + (
            f"; training consumes {p['training_consumes_samples_per_s']:.3f} samples/s "
            f"(warm pipeline = {p['warm_over_consumption']:.0f}x)"
            if "warm_over_consumption" in p
            else ""
        )
    ]


def _train_variant_lines(record: dict) -> list[str]:
    """The training step in mixed bfloat16 and with XLA, against the plain one."""
    lines = []
    if record.get("train_bf16"):
        t = record["train_bf16"]
        lines.append(
            f"training step ({t['profile']} {t['modality']}): float32 {t['float32']['median_step_s']:.3f} s, "
            f"mixed_bfloat16 {t['mixed_bfloat16']['median_step_s']:.3f} s ({t['speedup_mixed_bfloat16']:.2f}x); "
            f"evaluation loss after {t['steps']} steps {t['final_loss_relative_difference']:.2%} apart"
        )
    if record.get("train_xla"):
        t = record["train_xla"]
        steps = ", ".join(
            f"{m} {r['graph']['median_step_s'] * 1e3:.0f} -> {r['xla']['median_step_s'] * 1e3:.0f} ms"
            for m, r in t["modalities"].items()
        )
        lines.append(f"training step with XLA ({t['profile']}): {steps}")
    return lines


def _renderer_lines(record: dict) -> list[str]:
    if not record.get("renderer"):
        return []
    r = record["renderer"]
    return [f"renderer: {r['frames_per_s']:.1f} frames/s (640x480, {r['workers']} workers)"]


def _bf16_ate_lines(record: dict) -> list[str]:
    """The ATE of each network in bfloat16 against float32 (and streamed against windowed poses)."""
    if not record.get("bf16_ate"):
        return []
    lines = []
    b = record["bf16_ate"]
    for n in b.get("networks", [b]):  # a record from before 2026-12-24: one network, the fused one
        lines.append(
            f"bf16 vs float32 ATE ({b['experiment']}/{b['sequence']}, {n.get('modality', 'fused')}): "
            f"{n['ate_rmse_m_float32']:.4f} m vs {n['ate_rmse_m_mixed_bfloat16']:.4f} m "
            f"({n['relative_difference']:.2%})"
            + (
                f", bfloat16 cast once {n['ate_rmse_m_bfloat16']:.4f} m ({n['relative_difference_bfloat16']:.2%})"
                if "ate_rmse_m_bfloat16" in n
                else ""
            )
            + (
                f"; metrics.json reports {n['metrics_json_ate_rmse_m']:.4f} m for this model"
                if n.get("metrics_json_ate_rmse_m") is not None
                else ""
            )
            + ("; its output is its prior (zero head): the same in every dtype" if n.get("output_is_prior") else "")
        )
        if n.get("streamed_max_abs_diff_vs_windowed"):
            diffs = ", ".join(f"{k} {v:.1e}" for k, v in n["streamed_max_abs_diff_vs_windowed"].items())
            lines.append(f"  streamed against windowed poses (max abs difference): {diffs}")
    return lines


def _limit_text(row: dict) -> str:
    if "fraction_of_limit" not in row:
        return ""
    return f"  {row['fraction_of_limit']:6.1%} of {row['limit_pairs_per_s']:.2f} ({row['bound']}-bound)"

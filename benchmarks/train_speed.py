"""Training speed of the model on this machine (run by hand: python benchmarks/train_speed.py).

1. One MTRNN training epoch at the paper's sizes (48 sequences x 434 steps, 33 IO + 100 fast +
   10 slow units; forward, BPTT, Adam update of weights, biases and Cs(0)): the hand-written
   BPTT against a plain eager-autograd Python loop, timed in alternating rounds so that drifts
   in machine speed hit both alike. Prints min and median ms/epoch and their ratio.
2. CAE training throughput (images/s, batch 32) at the quick and paper widths.
3. CAE encoder latency at batch 1; quick-width CAE training in float32 against channels-last
   memory with bfloat16 autocast (images/s and the loss each reaches from the same weights), the
   training setting `--cae-precision bfloat16` (`TrainConfig.cae_precision`).
4. Where the hand-written epoch's time goes (torch's profiler, per epoch): the per-step products
   of the recurrence (forward and BPTT), the weight-gradient product, the data's drive, the
   elementwise work, copies, the optimiser and the rest.

Thread counts: 2 (this machine's cores) for the batched MTRNN epoch and the CAE training, the
regime in which they run; the batch-1 encoder is timed with 1 and with 2 threads.
"""

from __future__ import annotations

import argparse
import statistics
import time
from collections.abc import Callable

import torch

from toolsense.model.cae import CAE, reconstruction_loss
from toolsense.model.presets import preset
from toolsense.model.mtrnn import MTRNN, sequence_losses_eager

SEQUENCES, STEPS = 48, 434


def mtrnn_epoch_timer(implementation: str, seed: int) -> Callable[[], float]:
    """A function that runs one training epoch and returns its wall time in seconds."""
    config = preset("paper").model
    generator = torch.Generator().manual_seed(seed)
    model = MTRNN(config.io_size, config.mtrnn, generator=generator)
    targets = torch.rand(SEQUENCES, STEPS, config.io_size, generator=generator) * 1.8 - 0.9
    slow_table = torch.zeros(SEQUENCES, config.mtrnn.slow_size, requires_grad=True)
    optimizer = torch.optim.Adam([model.weight, model.bias, slow_table], lr=1e-3)
    rate = config.mtrnn.feedback_rate_train

    def losses() -> torch.Tensor:
        if implementation == "hand-written":
            return model.sequence_losses(slow_table, targets, rate)
        return sequence_losses_eager(model, slow_table, targets, rate)

    def epoch() -> float:
        start = time.perf_counter()
        optimizer.zero_grad(set_to_none=True)
        losses().sum().backward()
        optimizer.step()
        return time.perf_counter() - start

    return epoch


def check_gradients_agree() -> float:
    """Largest relative difference between the two implementations' weight gradients."""
    config = preset("paper").model
    generator = torch.Generator().manual_seed(7)
    model = MTRNN(config.io_size, config.mtrnn, generator=generator)
    targets = torch.rand(SEQUENCES, STEPS, config.io_size, generator=generator) * 1.8 - 0.9
    slow = torch.zeros(SEQUENCES, config.mtrnn.slow_size, requires_grad=True)
    grads = []
    for compute in (lambda: model.sequence_losses(slow, targets, 0.9),
                    lambda: sequence_losses_eager(model, slow, targets, 0.9)):
        grads.append(torch.autograd.grad(compute().sum(), [model.weight, slow]))
    return max(float((a - b).abs().max() / b.abs().max()) for a, b in zip(*grads))


def benchmark_mtrnn(rounds: int, epochs_per_round: int) -> None:
    torch.set_num_threads(2)
    timers = {name: mtrnn_epoch_timer(name, seed=0) for name in ("hand-written", "eager")}
    for timer in timers.values():  # warm-up: allocator, thread pool
        timer(), timer()
    times: dict[str, list[float]] = {name: [] for name in timers}
    for _ in range(rounds):
        for name, timer in timers.items():
            times[name] += [timer() for _ in range(epochs_per_round)]
    print(f"MTRNN epoch, {SEQUENCES} x {STEPS} steps, forward + BPTT + Adam, 2 threads, "
          f"{rounds} alternating rounds x {epochs_per_round} epochs:")
    for name, values in times.items():
        print(f"  {name:<13} min {1e3 * min(values):7.1f} ms   median "
              f"{1e3 * statistics.median(values):7.1f} ms")
    fast, eager = times["hand-written"], times["eager"]
    print(f"  speed-up      min {min(eager) / min(fast):5.2f} x   median "
          f"{statistics.median(eager) / statistics.median(fast):5.2f} x")
    print(f"  gradients: largest relative difference {check_gradients_agree():.2e}")


# torch operators by what they do in the hand-written epoch (the rest is "other")
TIME_GROUPS = {
    "recurrence products (addmm_ per step)": ("aten::addmm_", "aten::addmm"),
    "weight-gradient product (mm)": ("aten::mm",),
    "data drive (baddbmm)": ("aten::baddbmm",),
    "elementwise": ("aten::sigmoid", "aten::addcmul_", "aten::addcmul", "aten::mul_", "aten::mul", "aten::sub",
                    "aten::sub_", "aten::add_", "aten::add", "aten::square", "aten::sum", "aten::fill_", "aten::zero_"),
    "copies": ("aten::copy_", "aten::clone"),
    "optimiser (Adam)": ("Optimizer.step#Adam.step",),
}


def profile_mtrnn(epochs: int, threads: int) -> None:
    """Per-epoch self time of the hand-written epoch, grouped as ``TIME_GROUPS``."""
    from torch.profiler import ProfilerActivity, profile

    torch.set_num_threads(threads)
    timer = mtrnn_epoch_timer("hand-written", seed=0)
    for _ in range(3):
        timer()
    with profile(activities=[ProfilerActivity.CPU]) as profiler:
        for _ in range(epochs):
            timer()
    totals = {name: 0.0 for name in (*TIME_GROUPS, "other")}
    for event in profiler.key_averages():
        group = next((name for name, keys in TIME_GROUPS.items() if event.key in keys), "other")
        if group == "optimiser (Adam)":  # the step's own children are counted in their groups
            continue
        totals[group] += event.self_cpu_time_total / 1000.0 / epochs
    for event in profiler.key_averages():
        if event.key in TIME_GROUPS["optimiser (Adam)"]:
            totals["optimiser (Adam)"] = event.cpu_time_total / 1000.0 / epochs
    print(f"Where an MTRNN epoch's time goes, {threads} thread{'s' if threads > 1 else ''}, {epochs} profiled "
          f"epochs (self time, ms per epoch; the optimiser's total, its children also in their groups):")
    for name, value in totals.items():
        print(f"  {name:<40} {value:7.1f}")


def benchmark_cae(steps: int) -> None:
    torch.set_num_threads(2)
    print("CAE training, batch 32, 2 threads (images/s); encoder latency at batch 1:")
    for name in ("quick", "paper"):
        run = preset(name)
        cae = CAE(run.model.cae, generator=torch.Generator().manual_seed(0))
        optimizer = torch.optim.Adam(cae.parameters(), lr=1e-4)
        shape = (32, run.model.cae.image_height, run.model.cae.image_width, 3)
        images = torch.randint(0, 256, shape, dtype=torch.uint8,
                               generator=torch.Generator().manual_seed(1))
        batch = images.permute(0, 3, 1, 2).float().mul_(run.model.cae.pixel_scale)
        durations = []
        for step in range(steps + 2):
            start = time.perf_counter()
            optimizer.zero_grad(set_to_none=True)
            reconstruction_loss(cae(batch), batch).backward()
            optimizer.step()
            if step >= 2:
                durations.append(time.perf_counter() - start)
        channels = ",".join(map(str, run.model.cae.channels))
        print(f"  {name:<6} channels {channels:<20} training "
              f"{32 / statistics.median(durations):7.1f} images/s")
        cae.eval()
        single = batch[:1]
        for threads in (1, 2):
            torch.set_num_threads(threads)
            with torch.no_grad():
                for _ in range(5):
                    cae.encoder(single)
                latencies = []
                for _ in range(50):
                    start = time.perf_counter()
                    cae.encoder(single)
                    latencies.append(time.perf_counter() - start)
            print(f"         encoder batch 1, {threads} thread{'s' if threads > 1 else ' '}: "
                  f"median {1e3 * statistics.median(latencies):6.2f} ms, "
                  f"min {1e3 * min(latencies):6.2f} ms")
        torch.set_num_threads(2)


def benchmark_cae_formats(steps: int) -> None:
    """Quick-width CAE training in float32 against channels-last memory with bfloat16 autocast,
    from the same initial weights on the same batch, in alternating rounds: the throughput of
    each and the reconstruction loss each reaches after ``steps`` steps (whether bf16 holds it)."""
    torch.set_num_threads(2)
    run = preset("quick")
    config = run.model.cae
    images = torch.randint(0, 256, (32, config.image_height, config.image_width, 3), dtype=torch.uint8,
                           generator=torch.Generator().manual_seed(1))
    batch = images.permute(0, 3, 1, 2).float().mul_(config.pixel_scale)
    variants = {}
    for name, fast in (("float32", False), ("channels-last + bf16", True)):
        cae = CAE(config, generator=torch.Generator().manual_seed(0))
        inputs = batch
        if fast:
            cae, inputs = cae.to(memory_format=torch.channels_last), batch.contiguous(memory_format=torch.channels_last)
        variants[name] = (cae, torch.optim.Adam(cae.parameters(), lr=1e-4), inputs, fast, [], [])
    for _ in range(steps):
        for cae, optimizer, inputs, fast, durations, losses in variants.values():
            start = time.perf_counter()
            optimizer.zero_grad(set_to_none=True)
            with torch.autocast("cpu", dtype=torch.bfloat16, enabled=fast):
                output = cae(inputs)
            loss = reconstruction_loss(output.float(), inputs)
            loss.backward()
            optimizer.step()
            durations.append(time.perf_counter() - start)
            losses.append(float(loss.detach()))
    print(f"CAE training formats, quick width, batch 32, 2 threads, {steps} alternating steps from the same weights:")
    for name, (_, _, _, _, durations, losses) in variants.items():
        print(f"  {name:<22} {32 / statistics.median(durations[2:]):7.1f} images/s   loss after {steps} steps "
              f"{losses[-1]:.6f} (first {losses[0]:.6f})")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("--epochs-per-round", type=int, default=4)
    parser.add_argument("--cae-steps", type=int, default=6)
    parser.add_argument("--profile-epochs", type=int, default=5)
    parser.add_argument("--format-steps", type=int, default=40, help="steps of the CAE format comparison")
    arguments = parser.parse_args()
    print(f"torch {torch.__version__}, CPU capability {torch.backends.cpu.get_cpu_capability()}")
    benchmark_mtrnn(arguments.rounds, arguments.epochs_per_round)
    for threads in (1, 2):
        profile_mtrnn(arguments.profile_epochs, threads)
    benchmark_cae(arguments.cae_steps)
    benchmark_cae_formats(arguments.format_steps)


if __name__ == "__main__":
    main()

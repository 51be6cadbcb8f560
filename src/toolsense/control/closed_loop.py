"""The closed loop in the kitchen: stir and sense, search Cs(0), then generate the motion online.

One trial (paper, Sec. III-B and IV-B):

1. reset the world with an ingredient, amount and seed; run the fixed stirring motion and keep
   what the robot senses (the active perception part);
2. encode the frames with the CAE, scale the rest to [-0.9, 0.9] with the model's bounds, and
   search Cs(0) by Eq. 8 (``toolsense.perception``);
3. the gap: the spatula is taken away (not sensed, as in the paper); a ``slide_frame`` model's
   turner slide is lined up with the blocks the head camera now sees (`ClosedLoop.line_up`), a
   ``task_frame`` model's ladle scoop raised as the bed perception recognised calls for;
4. motion generation at 10 Hz: every step the live observation is mixed with the network's own
   prediction at the generation feedback rate (the paper's 0.8, 20 % live data; a model setting
   and ``LoopSettings.generation_feedback_rate``), the MTRNN steps once, and
   the predicted joint angles, gripper opening and grip strength are sent to the robot
   (``LoopSettings.regression``, off as in the paper: Cs(0) is searched again every few steps over
   all sensed so far, ``toolsense.perception.error_regression``);
5. the four-stage judge scores the trial.

How the network's state enters the motion part (the paper does not say): from the Cs(0) found,
the network is re-run over the recorded stirring data at ``entry_feedback_rate`` (default: the
generation rate), exactly as a training sequence flows from its perception part into its motion
part; its prediction after the last stirring step is the first motion command.
"""

from __future__ import annotations

import dataclasses
import math
import time
import zlib
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch

from ..data.images import ImageSizeError, fit_image_size
from ..data.media import write_episode_video
from ..errors import ToolsenseError
from ..model.mtrnn import mix_feedback
from ..model.normalize import assemble_io
from ..model.trained import LatentCode, TrainedModel
from ..perception import SearchResult, SearchSettings, search_latent
from ..perception.error_regression import RegressionSettings, regress_latent
from ..world.config import WorldConfig
from ..world.ingredients import Kind, amount_text, default_catalogue
from ..world.judge import JudgeSettings, TrialMonitor
from ..world.kinematics import ArmIK, IKError
from ..world.kitchen import Kitchen, Observation
from ..world.layout import KitchenLayout
from ..world.truth import KitchenTruth
from .block_finder import CameraGeometry, empty_pot_view, find_blocks, slide_for_seen
from .demonstrator import block_slide
from .motor_space import FRAMED_SPACES, SlideFrame, joint_targets, motor_values, scoop_rise, slide_frame_of, tool_in_hand
from .scripted import SlideSettings

LINE_UP_STREAM = 0x511DE  # `ClosedLoop.line_up`'s generator: the trial's seed and this stream
LINE_UP_SOURCES = ("camera", "simulator")
FRAME_WEIGHTS = ("command", "generated")


class LoopError(ToolsenseError, ValueError):
    """A model and a world that cannot work together (image size, modalities, dimensions)."""


@dataclass(frozen=True)
class LoopSettings:
    search: SearchSettings = SearchSettings()
    generation_feedback_rate: float | None = None  # None: the model's (0.8 in the paper)
    entry_feedback_rate: float | None = None  # None: the generation feedback rate
    judge: JudgeSettings = JudgeSettings()
    # The finger servos track the commanded opening, squeezing with at most the grip strength, so
    # a predicted opening a few millimetres short of "closed" (the network's regression error) is
    # about the handle's own width and squeezes it with next to nothing: the tool slips out. So the
    # gripper is a two-state latch, as robot-learning policies commonly treat it: once the
    # predicted opening falls below ``close_below`` (m; handles are 1 cm thick, the demonstrations
    # open to 6 cm to take one) it is sent as fully closed, and the predicted grip strength sets
    # the squeeze, until the prediction rises above ``open_above``; in between the prediction is
    # sent as it is while open. ``close_below`` None: every opening is sent as predicted.
    close_below: float | None = 0.02
    open_above: float = 0.045
    # Cs(0) searched again while the motion runs (``toolsense.perception.error_regression``); None:
    # once, over the stirring, as the paper does
    regression: RegressionSettings | None = None
    # where a ``slide_frame`` model's slide is lined up from (`ClosedLoop.line_up`): "camera", the
    # blocks the head camera sees (`toolsense.control.block_finder`), or "simulator", their true
    # poses (a privileged view: the frame's ceiling)
    line_up: str = "camera"
    # the slides the line-up chooses among, as the demonstrator does (`slide_under`): its
    # directions (``yaw_range_deg``) and what it prefers
    line_up_slide: SlideSettings = SlideSettings()
    # a pose-space model's held turner: its blade kept this far (m) inside the pot's wall, as the
    # demonstrator ends its slides (`toolsense.control.motor_space.inside_the_wall`); None: as generated
    wall_margin: float | None = None
    # ... its held ladle: the cup's outline let reach at most this far (m) past the pot's wall, as
    # far as the demonstrator presses it there as it scoops up (its commands: 12-19 mm,
    # `benchmarks/demo_contact.py`); None: as generated. The tool held is the one at whose rack
    # place the gripper closed (`tool_in_hand`).
    ladle_wall_reach: float | None = None
    # the arm eases off where the wrist feels more than this force (N): the next command's joint
    # targets are drawn toward the measured joints by force_limit / |force|, so a tool driven into
    # the pot's wall or bottom is not wrenched out of the fingers (`ease_off`); the demonstrations
    # reach 8-60 N in their motion parts (`benchmarks/demo_contact.py`); None: as generated
    force_limit: float | None = None
    # what weighs a slide frame's pose (`frame_weight`) as a generated row becomes a command:
    # "command", the command in force, as the training data weigh each row by the row before it;
    # "generated", the generated row itself (its pose as the frame sees it), so that a command the
    # arm's top speed cut short does not weigh the next one (`joint_targets`)
    frame_weight: str = "command"

    def guards(self) -> dict[str, float | None] | None:
        """The guards on the commands that are set, by name (a trial's record keeps them); None: none."""
        guards = {"wall_margin": self.wall_margin, "ladle_wall_reach": self.ladle_wall_reach, "force_limit": self.force_limit}
        return guards if any(value is not None for value in guards.values()) else None

    def __post_init__(self) -> None:
        if self.line_up not in LINE_UP_SOURCES:
            raise LoopError(f"loop settings: field 'line_up': must be one of {', '.join(LINE_UP_SOURCES)}, "
                            f"got {self.line_up!r}")
        if self.frame_weight not in FRAME_WEIGHTS:
            raise LoopError(f"loop settings: field 'frame_weight': must be one of {', '.join(FRAME_WEIGHTS)}, "
                            f"got {self.frame_weight!r}")


@dataclass
class TrialRecord:
    """What one closed-loop trial chose and achieved (JSON-able through ``to_dict``)."""

    ingredient: str
    amount: float
    unit: str
    seed: int
    search_mode: str
    sensor_balance: str  # how the modalities weighed in the search's Eq. 8
    slow_state: list[float]
    search_loss: float
    search_iterations: int
    search_seconds: float
    generation_feedback_rate: float  # alpha of Eq. 4: the share of the network's own prediction in its input
    entry_feedback_rate: float  # ... while re-running the stirring steps from the found Cs(0)
    nearest_training: dict[str, Any]
    # the ``random`` baseline's drawn training sequence (index, name, ingredient, amount); None otherwise
    drawn_training: dict[str, Any] | None
    first_tool: str | None
    mean_grip: float
    stages: dict[str, Any]
    step_ms: float  # mean cost of one motion-generation step (encode + MTRNN + de-normalise)
    # The held tool's tilt (deg, ``Kitchen.tool_tilt``), the median over the steps its cup or blade
    # was inside the pot: the tilt it worked at (0 upright; level: the ladle's cup at 70, the
    # turner's blade at 10; the demonstrator's ladle sweeps at -42). None if no tool got there.
    work_tilt_deg: float | None = None
    regression_settings: dict[str, Any] | None = None  # ``LoopSettings.regression`` as fields; None: off
    # with it: per regression the sensed step it followed, how far Cs(0) moved, Eq. 8's error
    # before and after, and the largest jump of a predicted motor value it caused (scaled units)
    regressions: list[dict[str, float]] | None = None
    final_slow_state: list[float] | None = None  # the Cs(0) in force at the end (regression only)
    # a ``slide_frame`` model's frame for the motion (`SlideFrame.to_dict`), where it was lined up
    # from (``LoopSettings.line_up``) and how many blocks the camera saw; None for other motor spaces
    slide_frame: dict[str, float] | None = None
    # the guards on the commands (``LoopSettings.wall_margin``, ``ladle_wall_reach``, ``force_limit``);
    # None: none was set
    guards: dict[str, float | None] | None = None
    # an ensemble's trial (`toolsense.control.ensemble`): per member its model, the Cs(0) it found,
    # the pair it recognised, the tool its own motion would close on, and whether it drove the
    # motion; the keys above are the first driving member's. None: one model
    ensemble: list[dict[str, Any]] | None = None
    arrays: dict[str, np.ndarray] = field(default_factory=dict, repr=False)

    @property
    def success(self) -> bool:
        return bool(self.stages.get("success"))

    def to_dict(self) -> dict[str, Any]:
        out = asdict(self)
        out.pop("arrays")
        return out


class ClosedLoop:
    """A trained model driving the kitchen's robot."""

    def __init__(self, model: TrainedModel, settings: LoopSettings = LoopSettings()) -> None:
        self.model = model
        self.settings = settings
        config = model.config.model
        self.io_layout = config.io_layout
        self.generation_rate = (settings.generation_feedback_rate if settings.generation_feedback_rate is not None
                                else config.mtrnn.feedback_rate_generation)
        self.entry_rate = settings.entry_feedback_rate if settings.entry_feedback_rate is not None else self.generation_rate
        for name, rate in (("generation_feedback_rate", self.generation_rate), ("entry_feedback_rate", self.entry_rate)):
            if not 0.0 <= rate <= 1.0:
                raise LoopError(f"loop settings: field {name!r}: must be within [0, 1], got {rate!r}")
        self.cae = config.cae
        self.motor_space = config.motor_space
        self._closed = False  # the gripper latch (see ``LoopSettings.close_below``)
        self._held_tool: str | None = None  # the tool the latch closed on (`tool_in_hand`)
        self._arm_ik: ArmIK | None = None  # for a ``grip_pose`` motor space: the one `use_layout` chose
        self._frame = SlideFrame()  # a ``slide_frame`` motor space's frame: `line_up` sets it for the motion
        self._blocks_seen: int | None = None  # how many blocks the camera saw when it did

    def check_world(self, config: WorldConfig) -> None:
        """Refuse a world whose camera the model's CAE cannot take (``LoopError``, one line)."""
        try:
            fit_image_size(np.zeros((1, config.image_height, config.image_width, 3), np.uint8),
                           self.cae.image_height, self.cae.image_width, "world camera")
        except ImageSizeError as error:
            raise LoopError(str(error)) from None

    def use_layout(self, layout: KitchenLayout) -> None:
        """Take the arm of ``layout`` for the conversions of a ``grip_pose`` motor space (`run` does)."""
        if self.motor_space != "joints" and (self._arm_ik is None or self._arm_ik.layout != layout):
            self._arm_ik = ArmIK(layout)

    def raw_motor(self, observations: list[Observation], commands: list[np.ndarray]) -> np.ndarray:
        """(T, 7) the motor values the model was trained on (``ModelConfig.motor_source``), before
        its motor space: the commands' joints and opening, or the measured ones."""
        if self.model.config.model.motor_source == "command":
            return np.stack([np.asarray(c)[:7] for c in commands])
        return np.stack([o.joints for o in observations])

    def io_rows(self, observations: list[Observation], commands: list[np.ndarray],
                before: np.ndarray | None = None) -> np.ndarray:
        """The (T, io) matrix in the model's layout: CAE features and scaled data.

        ``commands[t]`` is the action in force when ``observations[t]`` was taken; the motor
        values are those commands' joints and opening, or the measured ones, as the model was
        trained (``ModelConfig.motor_source``); ``before``, the motor values before the first row's
        (the command in force before ``commands[0]``, or the joints measured before
        ``observations[0]``): a slide frame weighs each row by the one before it, `motor_values`.
        """
        blocks = {
            "motor": motor_values(self._arm_ik, self.raw_motor(observations, commands), self.motor_space, self._frame,
                                  None if before is None else np.asarray(before)[:7]),
            "grip": np.stack([o.grip for o in observations]),
            "force": np.stack([o.force for o in observations]),
            "tactile": np.stack([o.tactile for o in observations]),
        }
        if self.model.config.model.modalities.image:
            images = fit_image_size(np.stack([o.image for o in observations]), self.cae.image_height, self.cae.image_width)
            blocks["image"] = self.model.encode_images(images)
        return assemble_io(self.io_layout, self.model.normalizer, blocks)

    def action_from(self, prediction: torch.Tensor, previous: np.ndarray,
                    sensed: Observation | None = None) -> np.ndarray:
        """The robot command from the network's IO prediction: joints, opening, grip in data units.

        ``previous``: the command in force (its arm joint targets, and its opening), where
        inverse kinematics starts from when the model's motor space is a pose, and what weighs
        a slide frame; ``sensed``: the last observation, which ``LoopSettings.force_limit`` reads."""
        values = self.model.split_io(prediction[0])
        motor = joint_targets(self._arm_ik, values["motor"], self.motor_space, previous, self._frame,
                              self._wall_margin(), self._held_tool, self.settings.frame_weight == "generated")
        if self.settings.force_limit is not None and sensed is not None:
            motor[:6] = ease_off(motor[:6], sensed.joints[:6], sensed.force[:3], self.settings.force_limit)
        grip = values["grip"]
        opening = motor[6:7].copy()
        if self.settings.close_below is not None:
            if self._closed and opening[0] > self.settings.open_above:
                self._closed = False
            elif opening[0] < self.settings.close_below:
                if not self._closed and self._arm_ik is not None:
                    self._held_tool = tool_in_hand(self._arm_ik.layout, self._arm_ik.forward(np.asarray(previous[:6])).position)
                self._closed = True
            if self._closed:
                opening[0] = 0.0
            else:
                self._held_tool = None
        return np.concatenate([motor[:6], opening, grip[:1]])

    def _wall_margin(self) -> float | None:
        """How far inside the pot's wall the tool in hand is kept (`LoopSettings`), None: not at all."""
        if self._held_tool == "turner":
            return self.settings.wall_margin
        if self._held_tool == "ladle" and self.settings.ladle_wall_reach is not None:
            return -self.settings.ladle_wall_reach
        return None

    def run(self, kitchen: Kitchen, seed: int, keep_arrays: bool = False) -> TrialRecord:
        """One trial: the five steps of this module's docstring."""
        self.check_world(kitchen.config)
        stirring, stirring_commands = self.stir(kitchen, seed)
        observed, search = self.perceive(kitchen, seed, stirring, stirring_commands)
        kitchen.remove_spatula()  # the gap
        self.line_up(kitchen, seed, self.model.latent_codes[search.nearest_training])
        generator = MotionGenerator(self, search.slow_state, observed, kitchen.config.stir_steps)
        motion = self.generate_motion(kitchen, generator, keep_arrays)
        return self.record(kitchen, seed, search, observed, stirring, motion)

    def prepare(self, kitchen: Kitchen) -> None:
        """Before a trial's stirring: the gripper latch open, the arm of this kitchen's layout,
        no slide frame (the stirring is seen as it is)."""
        self._closed = False
        self._held_tool = None
        self._frame = SlideFrame()
        self.use_layout(kitchen.layout)

    def line_up(self, kitchen: Kitchen, seed: int, recognised: LatentCode | None = None) -> SlideFrame:
        """Before the motion part of a ``slide_frame`` or ``task_frame`` model: the frame of the
        slide a cook would make under a block as it now lies (`slide_under`, the demonstrator's
        choice, at its natural variation's seed), which the network's slide is then lined up with;
        for a ``task_frame`` model also the rise of the ladle's scoop over the bed (`scoop_rise`).

        The blocks are those the head camera sees (`find_blocks`), or with ``LoopSettings.line_up``
        "simulator" their true poses. No block seen (a bed of grains, a liquid), or none that a
        turner could slide under: no slide, the motion as generated. The bed is the ``recognised``
        pair's (the training sequence whose Cs(0) lies nearest the one perception found: its
        amount and its ingredient's density), with "simulator" the true one; a block, or a pair
        not in the shipped catalogue: no rise."""
        self._frame, self._blocks_seen = SlideFrame(), None
        if self.motor_space not in FRAMED_SPACES:
            return self._frame
        rise = self._scoop_rise(kitchen, recognised) if self.motor_space == "task_frame" else 0.0
        self._frame = SlideFrame(rise=rise)
        rng = np.random.default_rng([int(seed), LINE_UP_STREAM])
        try:
            if self.settings.line_up == "simulator":
                if kitchen.ingredient.kind is not Kind.BLOCK:
                    return self._frame
                _, start, end, yaw = block_slide(kitchen, rng, slide=self.settings.line_up_slide)
            else:
                seen = find_blocks(kitchen.render(), empty_pot_view(kitchen), CameraGeometry.of(kitchen), kitchen.layout)
                self._blocks_seen = len(seen)
                if not seen:
                    return self._frame
                _, start, end, yaw = slide_for_seen(kitchen.layout, seen, rng, self.settings.line_up_slide)
        except IKError:
            return self._frame
        slide = slide_frame_of(kitchen.layout, (float(start[0]), float(start[1])), (float(end[0]), float(end[1])), yaw)
        self._frame = dataclasses.replace(slide, rise=rise)
        return self._frame

    def _scoop_rise(self, kitchen: Kitchen, recognised: LatentCode | None) -> float:
        if self.settings.line_up == "simulator":
            ingredient, amount = kitchen.ingredient, kitchen.amount
        else:
            catalogue = default_catalogue()
            if recognised is None or recognised.ingredient not in catalogue:
                return 0.0
            ingredient, amount = catalogue[recognised.ingredient], recognised.amount
        return 0.0 if ingredient.kind is Kind.BLOCK else scoop_rise(amount, ingredient.bulk_density)

    def perceive(self, kitchen: Kitchen, seed: int, stirring: list[Observation],
                 commands: list[np.ndarray]) -> tuple[np.ndarray, SearchResult]:
        """Step 2: the stirring's IO rows and the Cs(0) that explains them (Eq. 8)."""
        observed = self.io_rows(stirring, commands)
        search = search_latent(self.model, observed, self.settings.search,
                               rng=baseline_generator(kitchen.ingredient.name, kitchen.amount, seed))
        return observed, search

    def stir(self, kitchen: Kitchen, seed: int) -> tuple[list[Observation], list[np.ndarray]]:
        """Step 1: reset, stir, and keep what the robot sensed and the commands in force."""
        kitchen.reset(seed)
        self.prepare(kitchen)
        commands: list[np.ndarray] = []
        stirring = kitchen.stir(on_step=lambda _: commands.append(kitchen.command))
        return stirring, commands

    def generate_motion(self, kitchen: Kitchen, generator: MotionGenerator | Any, keep_arrays: bool) -> _Motion:
        """Step 4, judged as it goes (step 5's monitor watches every step). ``generator``: a
        `MotionGenerator`, or anything with its ``command`` and ``observe`` (an ensemble's)."""
        motion = _Motion(TrialMonitor(KitchenTruth(kitchen), self.settings.judge), kept=keep_arrays)
        for _ in range(kitchen.config.motion_steps):
            tick = time.perf_counter()
            action = generator.command(kitchen.command[:7])
            motion.seconds += time.perf_counter() - tick
            observation = kitchen.step(action)
            motion.monitor.observe()
            motion.grips.append(float(kitchen.command[7]))
            held = motion.monitor.held
            if held is not None and kitchen.layout.inside_pot(kitchen.tool_working_point(held), above_rim=0.0)[0]:
                motion.working_tilts.append(math.degrees(kitchen.tool_tilt(held)))
            tick = time.perf_counter()
            generator.observe(observation, kitchen.command)
            motion.seconds += time.perf_counter() - tick
            if motion.kept:
                motion.keep(observation, kitchen.command, motion.monitor.truth.ground_truth().amount("bowl"))
        if self.settings.regression is not None:
            motion.regressions, motion.slow_state = generator.regressions, generator.slow_state
        return motion

    def record(self, kitchen: Kitchen, seed: int, search: SearchResult, observed: np.ndarray,
               stirring: list[Observation], motion: _Motion) -> TrialRecord:
        """Step 5: the judge's verdict with what the search found and the motion cost."""
        record = motion.monitor.verdict()
        nearest = self.model.latent_codes[search.nearest_training]
        drawn = None if search.drawn_training is None else self.model.latent_codes[search.drawn_training]
        arrays: dict[str, np.ndarray] = {}
        if motion.kept:
            arrays = {"image": np.stack([o.image for o in stirring] + motion.images),
                      **{key: np.concatenate([np.stack([getattr(o, key) for o in stirring]), np.stack(v)])
                         for key, v in motion.traces.items()},
                      "search_loss": np.asarray(search.loss_curve),
                      "command": np.stack(motion.commands),  # (motion steps, 8): what the network sent
                      "perception_io": observed,  # the scaled stirring data the search explained
                      "bowl": np.asarray(motion.bowl)}  # (motion steps,): the judge's amount in the bowl
        steps = kitchen.config.motion_steps
        return TrialRecord(
            ingredient=kitchen.ingredient.name, amount=kitchen.amount, unit=kitchen.ingredient.kind.amount_unit,
            seed=int(seed), search_mode=search.mode, sensor_balance=self.settings.search.sensor_balance,
            slow_state=[float(v) for v in search.slow_state],
            search_loss=float(search.loss), search_iterations=search.iterations,
            search_seconds=float(search.seconds),
            generation_feedback_rate=float(self.generation_rate), entry_feedback_rate=float(self.entry_rate),
            nearest_training=_code_entry(nearest),
            drawn_training=None if drawn is None else _code_entry(drawn),
            first_tool=record.first_tool, mean_grip=float(np.mean(motion.grips)) if motion.grips else 0.0,
            stages=record.to_dict(), step_ms=1000.0 * motion.seconds / max(steps, 1),
            work_tilt_deg=round(float(np.median(motion.working_tilts)), 2) if motion.working_tilts else None,
            regression_settings=None if self.settings.regression is None else asdict(self.settings.regression),
            regressions=motion.regressions,
            final_slow_state=None if motion.regressions is None else [float(v) for v in motion.slow_state],
            slide_frame=({**self._frame.to_dict(), "line_up": self.settings.line_up, "blocks_seen": self._blocks_seen,
                          "wall_margin": self.settings.wall_margin, "frame_weight": self.settings.frame_weight,
                          "line_up_slide": self.settings.line_up_slide.changes()}
                         if self.motor_space in FRAMED_SPACES else None),
            guards=self.settings.guards(),
            arrays=arrays,
        )


class MotionGenerator:
    """The network generating the motion part one step at a time (step 4 of the module's docstring).

    ``command`` gives the robot command from the network's current prediction; ``observe`` takes
    what the step sensed and the command in force, mixes it with the prediction at the
    generation feedback rate (Eq. 4) and steps the MTRNN once. The closed loop alternates the
    two; a collection of the states a policy visits (`toolsense.control.policy_states`) does too.
    With ``LoopSettings.regression`` it keeps the inputs it was given, searches Cs(0) again every
    few steps over them (`regress_latent`) and re-runs the network from the new Cs(0).
    """

    def __init__(self, loop: ClosedLoop, slow_state: np.ndarray, observed: np.ndarray, stir_steps: int) -> None:
        """Enter the motion part: the network re-run from the Cs(0) found over the stirring data
        ``observed`` at the loop's entry feedback rate, as a training sequence flows into it."""
        self.loop = loop
        self.stir_steps = stir_steps
        self.slow_state = np.asarray(slow_state, dtype=np.float32)
        self.inputs = torch.as_tensor(observed[:stir_steps], dtype=torch.float32, device=loop.model.device)
        self.internal, self.prediction = self._run(self.slow_state, self.inputs)
        self.sensed = 0  # motion steps observed
        self._before: np.ndarray | None = None  # the command in force before the last one observed
        self._sensed: Observation | None = None  # the last observation
        self.regressions: list[dict[str, float]] = []

    def _run(self, slow_state: np.ndarray, inputs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """The network from ``slow_state`` over ``inputs`` as the loop fed them: the first in full,
        the stirring's at the entry feedback rate, the motion's at the generation rate."""
        loop, mtrnn = self.loop, self.loop.model.mtrnn
        with torch.no_grad():
            internal = mtrnn.initial_state(torch.as_tensor(slow_state[None], dtype=torch.float32,
                                                           device=loop.model.device))
            prediction = inputs[:1]
            for t in range(inputs.shape[0]):
                rate = loop.entry_rate if t < self.stir_steps else loop.generation_rate
                io_input = inputs[t:t + 1] if t == 0 else mix_feedback(prediction, inputs[t:t + 1], rate)
                internal = mtrnn.step(internal, io_input)
                prediction = mtrnn.prediction(internal)
        return internal, prediction

    def command(self, previous: np.ndarray) -> np.ndarray:
        """The next robot command (8,); ``previous``: the command in force (arm joint targets and opening)."""
        return self.loop.action_from(self.prediction, previous, self._sensed)

    def observe(self, observation: Observation, command: np.ndarray) -> None:
        """The step's observation and the command it was taken under (the kitchen's, as sent)."""
        loop = self.loop
        mtrnn = loop.model.mtrnn
        with torch.no_grad():
            before = None if self._sensed is None else loop.raw_motor([self._sensed], [self._before])[0]
            live = torch.as_tensor(loop.io_rows([observation], [command], before), dtype=torch.float32,
                                   device=loop.model.device)
            self.internal = mtrnn.step(self.internal, mix_feedback(self.prediction, live, loop.generation_rate))
            self.prediction = mtrnn.prediction(self.internal)
        self._before = command
        self._sensed = observation
        self.sensed += 1
        settings = loop.settings.regression
        if settings is None:
            return
        self.inputs = torch.cat([self.inputs, live])
        if settings.due(self.sensed):
            self._regress(settings)

    def _regress(self, settings: RegressionSettings) -> None:
        rate = settings.feedback_rate if settings.feedback_rate is not None else self.loop.generation_rate
        result = regress_latent(self.loop.model, self.inputs, self.slow_state, rate, settings)
        moved = float(np.linalg.norm(result.slow_state - self.slow_state))
        jump = 0.0
        if moved > 0.0:
            before = self.prediction
            self.slow_state = result.slow_state
            self.internal, self.prediction = self._run(self.slow_state, self.inputs)
            motor = next(block for block in self.loop.io_layout if block.name == "motor")
            jump = float((self.prediction - before)[0, motor.start:motor.stop].abs().max())
        self.regressions.append({"sensed_steps": self.sensed, "moved": round(moved, 6),
                                 "loss_before": round(result.loss_before, 6), "loss_after": round(result.loss_after, 6),
                                 "motor_jump": round(jump, 6)})


def ease_off(targets: np.ndarray, measured: np.ndarray, force: np.ndarray, limit: float) -> np.ndarray:
    """Arm joint ``targets`` drawn toward the ``measured`` joints by ``limit`` / |``force``| where
    the wrist feels more than ``limit`` (N), else unchanged. The joint servos push in proportion
    to how far the targets lie from where the arm is, so this scales the push back to about the
    limit: a guarded move, as a cook eases off a spoon that meets the pot."""
    felt = float(np.linalg.norm(force))
    if felt <= limit:
        return np.asarray(targets, dtype=np.float64).copy()
    measured = np.asarray(measured, dtype=np.float64)
    return measured + (np.asarray(targets, dtype=np.float64) - measured) * (limit / felt)


def baseline_generator(ingredient: str, amount: float, seed: int) -> np.random.Generator:
    """The ``random`` baseline's generator for one trial: seeded by the trial, so a re-run draws the
    same training sequence, and by its ingredient and amount, so that the trials of one seed do not
    all draw the same one."""
    return np.random.default_rng([int(seed), zlib.crc32(ingredient.encode()), int(round(1000 * amount))])


def _code_entry(code: LatentCode) -> dict[str, Any]:
    return {"index": code.index, "name": code.name, "ingredient": code.ingredient, "amount": code.amount}


@dataclass
class _Motion:
    """What the motion part leaves for the record: the judge, and what was sent and sensed."""

    monitor: TrialMonitor
    kept: bool = False  # whether the frames, traces and commands are kept (``run``'s ``keep_arrays``)
    seconds: float = 0.0  # spent computing commands (encode, MTRNN, de-normalise), not simulating
    grips: list[float] = field(default_factory=list)
    working_tilts: list[float] = field(default_factory=list)  # deg, while the held tool works in the pot
    commands: list[np.ndarray] = field(default_factory=list)
    bowl: list[float] = field(default_factory=list)  # the judge's amount in the bowl after each step
    images: list[np.ndarray] = field(default_factory=list)
    traces: dict[str, list[np.ndarray]] = field(
        default_factory=lambda: {key: [] for key in ("joints", "grip", "force", "tactile")})
    regressions: list[dict[str, float]] | None = None  # the generator's, with ``LoopSettings.regression``
    slow_state: np.ndarray | None = None  # the Cs(0) in force at the end, likewise

    def keep(self, observation: Observation, command: np.ndarray, bowl: float) -> None:
        self.commands.append(command)
        self.bowl.append(bowl)
        self.images.append(observation.image)
        for key in self.traces:
            self.traces[key].append(getattr(observation, key))


def write_trial_video(record: TrialRecord, path: str | Path, stir_steps: int, control_hz: float) -> Path:
    """The camera view of a trial kept with ``keep_arrays`` beside its sensor traces."""
    traces = {key: record.arrays[key] for key in ("joints", "force", "tactile", "grip")}
    return write_episode_video(record.arrays["image"], traces, path, control_hz=control_hz, phase_boundary=stir_steps,
                               title=f"{record.ingredient} {amount_text(record.amount, record.unit)}, seed {record.seed}")

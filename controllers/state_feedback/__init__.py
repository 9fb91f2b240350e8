"""State feedback: Nascimento (2021)'s designs, on its Quanser BB01 and on the UFPA bench.

Modules, bottom up:

- :mod:`.plants`: the plants linearised (Nascimento (2021)'s Quanser numbers, ``linear_model``;
  the UFPA bench's rotation coupling; the Quanser bench's rolling radius);
- :mod:`.design`: gain design (``place_gain``, ``observer_gain``, ``lqr_gain``, ``dlqr_gain``,
  reference gains, the zero-order hold);
- :mod:`.linear`: linear closed loops and their exact step responses;
- :mod:`.tables`: the paper's designs, printed numbers and readings, and its tables;
- :mod:`.bench_model`, :mod:`.tunings`, :mod:`.estimator`, :mod:`.bench_controller`: the
  controller on the UFPA bench (:class:`BenchStateFeedback`);
- :mod:`.registry`: the registered ``"place"``, ``"lqr"``, ``"lqr_bench"``, ``"lqr_fast"``;
- :mod:`.quanser`: the controller on the Quanser bench (:class:`QuanserStateFeedback`);
- :mod:`.step_runs`: its design's step responses on linear plants (:func:`linear_step`), for
  the reports.

Importing the package registers the controllers. ``docs/controllers.md`` derives the bench
design; ``docs/nascimento2021.md`` compares the paper's numbers with these.
"""

from controllers.state_feedback.bench_controller import BenchStateFeedback
from controllers.state_feedback.bench_model import (
    OBS_MODES,
    SUPPORTED_PRESETS,
    BenchModel,
    bench_model,
    design_model,
    observer_model,
    plant_matrices,
    plant_zoh,
    sensor_latency,
    servo_time_constant,
)
from controllers.state_feedback.design import (
    dlqr_gain,
    feedback_eigenvalues,
    lqr_gain,
    observer_gain,
    paper_reference_gain,
    place_gain,
    reference_gain,
    zoh,
)
from controllers.state_feedback.estimator import BenchEstimator
from controllers.state_feedback.linear import (
    StepSimulation,
    closed_loop,
    observer_error_settling,
    simulate_step,
)
from controllers.state_feedback.plants import (
    LINEAR_MODEL_PRESETS,
    QUANSER_BB01,
    QuanserBB01Params,
    bench_linear_model,
    linear_model,
    rotation_coupling,
)
from controllers.state_feedback.quanser import (
    LINKAGE_MAPS,
    NASCIMENTO_LQR,
    NASCIMENTO_PLACE,
    QUANSER_KWARGS,
    QuanserStateFeedback,
    beam_angle_command,
    is_quanser_env,
    to_paper_state,
)
from controllers.state_feedback.registry import (
    CONTROLLER_KWARGS,
    PRESET_FACTORIES,
    PRESET_MODULES,
    register_preset_factory,
)
from controllers.state_feedback.step_runs import StepRun, linear_step, step_run_metrics
from controllers.state_feedback.tables import (
    NASCIMENTO_DESIGNS,
    NASCIMENTO_OBSERVER_POLES,
    NASCIMENTO_PRINTED_OBSERVER_GAIN,
    NASCIMENTO_SPEC,
    NascimentoDesign,
    NascimentoRow,
    NascimentoSpec,
    design_gain,
    gains_markdown,
    lqr_markdown,
    nascimento_response_table,
    response_table_markdown,
)
from controllers.state_feedback.tunings import TUNINGS, Tuning

__all__ = [
    "BenchEstimator",
    "BenchModel",
    "BenchStateFeedback",
    "CONTROLLER_KWARGS",
    "LINEAR_MODEL_PRESETS",
    "LINKAGE_MAPS",
    "NASCIMENTO_DESIGNS",
    "NASCIMENTO_LQR",
    "NASCIMENTO_OBSERVER_POLES",
    "NASCIMENTO_PLACE",
    "NASCIMENTO_PRINTED_OBSERVER_GAIN",
    "NASCIMENTO_SPEC",
    "NascimentoDesign",
    "NascimentoRow",
    "NascimentoSpec",
    "OBS_MODES",
    "PRESET_FACTORIES",
    "PRESET_MODULES",
    "QUANSER_BB01",
    "QUANSER_KWARGS",
    "QuanserBB01Params",
    "QuanserStateFeedback",
    "StepRun",
    "StepSimulation",
    "SUPPORTED_PRESETS",
    "TUNINGS",
    "Tuning",
    "beam_angle_command",
    "bench_linear_model",
    "bench_model",
    "closed_loop",
    "design_gain",
    "design_model",
    "dlqr_gain",
    "feedback_eigenvalues",
    "gains_markdown",
    "is_quanser_env",
    "linear_model",
    "linear_step",
    "lqr_gain",
    "lqr_markdown",
    "nascimento_response_table",
    "observer_error_settling",
    "observer_gain",
    "observer_model",
    "paper_reference_gain",
    "place_gain",
    "plant_matrices",
    "plant_zoh",
    "reference_gain",
    "register_preset_factory",
    "response_table_markdown",
    "rotation_coupling",
    "sensor_latency",
    "servo_time_constant",
    "simulate_step",
    "step_run_metrics",
    "to_paper_state",
    "zoh",
]

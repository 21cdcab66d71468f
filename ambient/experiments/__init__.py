"""The experiments: what ``ambient reproduce`` runs, as plain functions over the public API,
and [``EXPERIMENTS``][ambient.experiments.EXPERIMENTS], the registry ``ambient reproduce``
loops over (each experiment's name, options and the files it writes).

The paper's Fig. 1 and Fig. 2 and the drift comparison on the rigid body; Lee 2010's two
quadrotor cases, flown by Lee's controller and by the ambient designs; the quadrotor
Monte-Carlo comparison from uniform attitudes; [``run_sweep``][ambient.experiments.run_sweep],
the rigid-body sweep of ``ambient sweep``; the attitude-estimation study and its scenarios (the
UKF-M benchmark); ``rotorpy``'s vehicles flown by ``rotorpy``'s controller and the ambient
designs; and the plots of these.
Each ``*_setup`` returns ``(system, controller, x0, ts)`` so the exact experiment can be rerun
or varied. The pinned constants of a study (save grids, step sizes, thresholds) live here, not
in the model namespaces.
"""

from .attitude_scenarios import Scenario as Scenario
from .attitude_scenarios import benchmark as benchmark
from .attitude_scenarios import benchmark_rates as benchmark_rates
from .attitude_scenarios import benchmark_sensors as benchmark_sensors
from .attitude_scenarios import bias_scenario as bias_scenario
from .attitude_scenarios import initial_estimate as initial_estimate
from .attitude_scenarios import large_error_scenario as large_error_scenario
from .attitude_scenarios import propagate_truth as propagate_truth
from .attitude_scenarios import scenario as scenario
from .estimation import EstimationStudy as EstimationStudy
from .estimation import estimation_study as estimation_study
from .estimation import plot_estimation as plot_estimation
from .lee_cases import CASE1_WEIGHTS as CASE1_WEIGHTS
from .lee_cases import CASE2_R0_PRINTED as CASE2_R0_PRINTED
from .lee_cases import LEE_TS as LEE_TS
from .lee_cases import CaseComparison as CaseComparison
from .lee_cases import CaseRun as CaseRun
from .lee_cases import ambient_controller as ambient_controller
from .lee_cases import ambient_setup as ambient_setup
from .lee_cases import case2_initial_attitude as case2_initial_attitude
from .lee_cases import case_initial_state as case_initial_state
from .lee_cases import case_reference as case_reference
from .lee_cases import lee_setup as lee_setup
from .lee_cases import run_case as run_case
from .montecarlo import MonteCarloComparison as MonteCarloComparison
from .montecarlo import MonteCarloRow as MonteCarloRow
from .montecarlo import markdown_table as markdown_table
from .montecarlo import median_interval as median_interval
from .montecarlo import monte_carlo_comparison as monte_carlo_comparison
from .montecarlo import paired_comparison as paired_comparison
from .montecarlo import paired_table as paired_table
from .montecarlo import recovered_by_angle as recovered_by_angle
from .montecarlo import sample_initial_states as sample_initial_states
from .montecarlo import sample_mismatched_plants as sample_mismatched_plants
from .montecarlo import tilt_and_yaw as tilt_and_yaw
from .montecarlo import tilt_table as tilt_table
from .output_feedback import JointGains as JointGains
from .output_feedback import JointTuningStudy as JointTuningStudy
from .output_feedback import OutputFeedbackStudy as OutputFeedbackStudy
from .output_feedback import QuadrotorOutputFeedback as QuadrotorOutputFeedback
from .output_feedback import joint_tuning_study as joint_tuning_study
from .output_feedback import output_feedback_setup as output_feedback_setup
from .output_feedback import quadrotor_output_feedback_setup as quadrotor_output_feedback_setup
from .output_feedback import run_output_feedback as run_output_feedback
from .output_feedback import run_quadrotor_output_feedback as run_quadrotor_output_feedback
from .output_feedback import write_output_feedback as write_output_feedback
from .paper import METRIC_LABELS as METRIC_LABELS
from .paper import PAPER_TS as PAPER_TS
from .paper import drift_setup as drift_setup
from .paper import run_drift as run_drift
from .paper import stabilization_setup as stabilization_setup
from .paper import tracking_setup as tracking_setup
from .plots import plot_drift_comparison as plot_drift_comparison
from .plots import plot_quadrotor_case as plot_quadrotor_case
from .plots import plot_quadrotor_monte_carlo as plot_quadrotor_monte_carlo
from .plots import plot_rotorpy_comparison as plot_rotorpy_comparison
from .quadrotor_tuning import QuadrotorTuningStudy as QuadrotorTuningStudy
from .quadrotor_tuning import TuningOutcome as TuningOutcome
from .quadrotor_tuning import quadrotor_tuning_study as quadrotor_tuning_study
from .quadrotor_tuning import tuned_against_untuned as tuned_against_untuned
from .registry import EXPERIMENTS as EXPERIMENTS
from .registry import Experiment as Experiment
from .registry import experiment as experiment
from .rotorpy import RotorpyRow as RotorpyRow
from .rotorpy import rotorpy_designs as rotorpy_designs
from .rotorpy import rotorpy_trajectory as rotorpy_trajectory
from .rotorpy import rotorpy_wind as rotorpy_wind
from .rotorpy import run_rotorpy_comparison as run_rotorpy_comparison
from .rotorpy import write_rotorpy_csv as write_rotorpy_csv
from .sweep import run_sweep as run_sweep

"""Figures and tables of the paper (Figs. 4-6, Tables 1-2) and of our checks, shared by the
notebooks (`notebooks/`), `softwrist reproduce` and `softwrist figs`: one drawing code path.

Every figure function takes data or objects and returns a matplotlib `Figure` without writing
anything; [`save_figure`][] writes it as PNG with the plotted data as CSV next to it (same stem),
[`save_table`][] a table as Markdown and CSV, all atomically. [`NOTEBOOK_OUTPUTS`][] lists what
each notebook promises to write. Implementation in private modules; this package re-exports.
"""

from ._comparison import RATES as RATES
from ._comparison import design_margin_rows as design_margin_rows
from ._comparison import design_margins as design_margins
from ._comparison import rate_comparison as rate_comparison
from ._comparison import rates_figure as rates_figure
from ._comparison import step_response_figure as step_response_figure
from ._comparison import stiffness_sweep_figure as stiffness_sweep_figure
from ._comparison import table2_rows as table2_rows
from ._hil import hil_motions_figure as hil_motions_figure
from ._hil import loop_timing_figure as loop_timing_figure
from ._identify import identifiability_figure as identifiability_figure
from ._identify import identification_fit_figure as identification_fit_figure
from ._identify import identified_vs_true_figure as identified_vs_true_figure
from ._model import beam_checks_figure as beam_checks_figure
from ._model import marker_zeros as marker_zeros
from ._model import motion_snapshots as motion_snapshots
from ._model import motions_figure as motions_figure
from ._model import open_loop_figure as open_loop_figure
from ._model import output_zeros_figure as output_zeros_figure
from ._model import static_shapes as static_shapes
from ._model import wrist_shapes_figure as wrist_shapes_figure
from ._registry import NOTEBOOK_OUTPUTS as NOTEBOOK_OUTPUTS
from ._registry import figures_folder as figures_folder
from ._registry import notebook_outputs as notebook_outputs
from ._registry import output_files as output_files
from ._registry import quick_mode as quick_mode
from ._save import figure_data as figure_data
from ._save import markdown_table as markdown_table
from ._save import new_figure as new_figure
from ._save import save_figure as save_figure
from ._save import save_figure_with_data as save_figure_with_data
from ._save import save_table as save_table
from ._sweeps import spring_sensitivity as spring_sensitivity
from ._sweeps import spring_sensitivity_figure as spring_sensitivity_figure
from ._sweeps import sweep_metric_figure as sweep_metric_figure
from ._training import PAPER_TABLE1 as PAPER_TABLE1
from ._training import regression_figure as regression_figure
from ._training import table1_rows as table1_rows
from ._training import training_figure as training_figure
from ._training import training_state_figure as training_state_figure

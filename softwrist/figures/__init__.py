"""Figure functions of the notebooks: each takes data or objects and returns a matplotlib
`Figure` (writes nothing); `save_figure_with_data` writes a figure with its plotted data."""

from ._hil import hil_motions_figure as hil_motions_figure
from ._hil import loop_timing_figure as loop_timing_figure
from ._identify import identifiability_figure as identifiability_figure
from ._identify import identification_fit_figure as identification_fit_figure
from ._identify import identified_vs_true_figure as identified_vs_true_figure
from ._save import save_figure_with_data as save_figure_with_data
from ._sweeps import spring_sensitivity as spring_sensitivity
from ._sweeps import spring_sensitivity_figure as spring_sensitivity_figure
from ._sweeps import sweep_metric_figure as sweep_metric_figure

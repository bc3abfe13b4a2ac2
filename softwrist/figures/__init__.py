"""Figure functions of the notebooks: each takes data or objects and returns a matplotlib
`Figure` (writes nothing); `save_figure_with_data` writes a figure with its plotted data."""

from ._save import save_figure_with_data as save_figure_with_data
from ._sweeps import spring_sensitivity as spring_sensitivity
from ._sweeps import spring_sensitivity_figure as spring_sensitivity_figure
from ._sweeps import sweep_metric_figure as sweep_metric_figure

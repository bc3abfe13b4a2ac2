"""Parameter studies over the simulated wrist: `softwrist sweep` (configs in `sweeps/*.toml`).

See `_config` (file layout), `_run` (groups, chunks, sharding, processes, resume, status) and
`_table` (the Parquet table and the plots).
"""

from ._command import add_arguments as add_arguments
from ._command import run as run
from ._command import run_sweep as run_sweep
from ._config import METRICS as METRICS
from ._config import PARAMETERS as PARAMETERS
from ._config import StudyConfig as StudyConfig
from ._config import load_config as load_config
from ._config import parse_config as parse_config
from ._config import quick_config as quick_config
from ._run import STATUSES as STATUSES
from ._run import init_distributed as init_distributed
from ._run import make_plan as make_plan
from ._run import run_group_chunk as run_group_chunk
from ._run import run_plan as run_plan
from ._run import scenario_inputs as scenario_inputs
from ._table import read_table as read_table
from ._table import results_table as results_table

"""Training the neuro-controller: the PID data set, supervised fits (trainlm-like
Levenberg-Marquardt, Adam), end-to-end training through the closed loop, and the training
figure. Implementation in private modules; this package re-exports the public names."""

from ._adam import train_adam as train_adam
from ._dataset import PIDDataset as PIDDataset
from ._dataset import load_dataset as load_dataset
from ._dataset import make_pid_dataset as make_pid_dataset
from ._dataset import save_dataset as save_dataset
from ._e2e import E2EConfig as E2EConfig
from ._e2e import E2EHistory as E2EHistory
from ._e2e import MarginData as MarginData
from ._e2e import e2e_batch as e2e_batch
from ._e2e import e2e_loss as e2e_loss
from ._e2e import load_checkpoint as load_checkpoint
from ._e2e import margin_data as margin_data
from ._e2e import margin_penalty as margin_penalty
from ._e2e import save_checkpoint as save_checkpoint
from ._e2e import train_e2e as train_e2e
from ._history import AdamHistory as AdamHistory
from ._history import LMHistory as LMHistory
from ._history import time_to_r as time_to_r
from ._lm import train_lm as train_lm
from ._plots import plot_training as plot_training
from ._scaling import MinMaxScaling as MinMaxScaling
from ._scaling import ScaledModel as ScaledModel
from ._supervised import fit_adam as fit_adam
from ._supervised import fit_lm as fit_lm

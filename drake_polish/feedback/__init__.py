"""Force-feedback models (torch) and their numpy inference.

`load_feedback(path, arch=None)` gives the numpy model of a checkpoint for the control loop
(inference.py); torch is imported only to read the file.
"""

from drake_polish.feedback.inference import NumpyFeedback, load_feedback, numpy_from_torch

__all__ = ["NumpyFeedback", "load_feedback", "numpy_from_torch"]

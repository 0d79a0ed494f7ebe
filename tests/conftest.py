import os
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
# plant_reference.py (the independent reference simulator) sits beside this file
sys.path.insert(0, str(Path(__file__).parent))
os.environ.setdefault("HYDRA_FULL_ERROR", "0")

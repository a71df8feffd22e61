"""What a therapist keeps: patients, prescriptions, sessions, trials, their
telemetry and clinical metrics, on SQLite or PostgreSQL (docs/store.md).

The app's interface::

    from pygard.store import Store
    with Store.open() as store:                       # or Store.open(dir, url="postgresql://...")
        p = store.add_patient("left", "arm")
        s = store.start_session(p.id, device="gard-1")
        rec = store.start_trial(s.id, "transparent", activity="breakout", map_ref="game:breakout")
        rec.append(telemetry_chunk)                   # as it arrives, any number of times
        rec.end(score=12, success=True)               # telemetry file hashed, metrics computed
        store.end_session(s.id)
"""
from .ids import KeyFile
from .records import Event, Exercise, MapRecord, Patient, Prescription, Session, Trial
from .store import Recorded, Store, TrialRecorder, default_data_dir
from .telemetry import COLUMNS, RATE_HZ

__all__ = ["Store", "TrialRecorder", "Recorded", "KeyFile", "Exercise", "MapRecord", "Patient", "Prescription",
           "Session", "Trial", "Event", "COLUMNS", "RATE_HZ", "default_data_dir"]

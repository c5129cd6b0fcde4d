"""The motion library: named recordings, trajectories and learned motions in one safe file.

See docs/library.md for the file format and the ``python -m core library`` commands.
"""

from core.io.library.autosave import RecordingAutosaver, RecoveredRecording, recover
from core.io.library.codec import SCHEMA_VERSION
from core.io.library.library import CLASH_POLICIES, Library, decode_bytes, unique_name
from core.io.library.migrate import MIGRATIONS, migrate
from core.io.library.motion import Motion
from core.io.library.transfer import (
    export_angles_csv,
    export_model_json,
    import_angles_csv,
    import_model_json,
    import_recording,
    is_library_spec,
    parse_spec,
    read_recording,
    save_motion_to_library,
)

__all__ = [
    "CLASH_POLICIES", "Library", "MIGRATIONS", "Motion", "RecordingAutosaver", "RecoveredRecording",
    "SCHEMA_VERSION", "decode_bytes", "export_angles_csv", "export_model_json", "import_angles_csv",
    "import_model_json", "import_recording", "is_library_spec", "migrate", "parse_spec", "read_recording", "recover",
    "save_motion_to_library", "unique_name",
]

"""The HDF5 results archive (docs/archive.md) — the only package that imports h5py.

Modules: ``identity`` (run identity and provenance), ``layout`` (the format as data and the
validation of a run before writing), ``store`` (:class:`Archive`, the readers) and ``single``
(single-run files written atomically).

One file holds one run (``ubfmpc run``, written by :func:`write_single_run`) or many
(``ubfmpc sweep``, appended through :class:`Archive`). Every other tool reads these files, so the
layout below is a contract; it may only grow by *adding* names.

Layout (``format_version = 1``)
-------------------------------
::

    / attrs: format = "ubfmpc-results", format_version = 1 (int64),
             ubfmpc_version (str, of the writer that created the file), created_utc (ISO 8601)
    /runs/<run_id>/                  run_id = first 16 hex digits of config_sha256
       attrs (str unless noted):
          name, status ("complete" | "failed"; written LAST), error ("" for complete runs),
          config_yaml (fully resolved), config_sha256 (64 hex digits), seed (int64),
          estimator, cost, git_commit (40 hex digits or "unknown"), git_dirty (bool),
          versions (JSON object: package → version), host, started_utc, finished_utc,
          wall_s (float64)
          additions: steps (int64, RunResult.steps), config_json (the canonical JSON of the
          resolved config; config_sha256 hashes its identity view, see below), platform
          (platform.platform() of the writer);
          the plant (0.2): plant (its name), state_names, input_names, output_names,
          state_units, input_units, output_units (JSON lists of str), C (float64 (ny, n));
          runs without them are the paper's robot's (n = 6, nu = 4, ny = 3);
          mpc_solver (0.2): the MPC solver that ran, "qr" or "riccati" ("" before)
       t (T,)  w (T,ny)  x (T,n)  y (T,ny)  x_hat (T,n)  x_lo (T,n)  x_hi (T,n)  u (T,nu)
       A (T,n,n)  B (T,n,nu)  cost (T,)                    float64 (cost = RunResult.cost_J)
       timing/{model,controller,plant,estimator} (T,)      float64 seconds
       events/empty (T,)                                   int64
       metrics/<name>                                      one dataset per figure of merit:
                                                           0-d for scalars, else its array
       extras/<name>                                       addition: RunResult.extras, dtype kept
    /tables/<name>                   one compound (structured) dataset per table, see
                                     :data:`TABLE1_DTYPE` for ``table1``

Storage: every non-empty array of a run is chunked along time (≈256 KiB chunks), with the shuffle
filter, gzip level 4 and a Fletcher-32 checksum — all built into libhdf5, so any HDF5 reader
(h5py, pandas, MATLAB, h5dump) reads the files and a damaged chunk raises instead of returning
wrong numbers. Values are stored losslessly: float64 arrays round-trip bit for bit (−0.0, NaN
payloads, ±inf included).

Run identity. ``config_sha256 = sha256(identity_json(config))`` of the fully resolved config
(a plain JSON-able dict that the caller passes beside the result): the canonical JSON of the
config without the keys at the neutral default of a feature that is off (``identity_config``,
the one list of them); ``run_id`` is its first 16 hex digits, so the stored ``config_sha256``
is exactly the digest the ``run_id`` truncates.

Crash safety (a writer killed with SIGKILL loses at most the run in flight).

1. A run group is visible to readers only once its ``status`` attribute is ``"complete"`` or
   ``"failed"``; readers ignore groups without it, and groups they cannot open.
2. :meth:`Archive.add_run` writes a run as an *unlinked* group — every dataset, every other
   attribute, flush, then ``status``, flush — and only then links it as ``/runs/<run_id>``
   (replacing an older group of that id) and flushes once more. The two big flushes write only
   new objects; the index of runs changes in the last flush alone, which touches a few small
   blocks.
3. While a run is written, libhdf5's metadata-cache evictions are off, so nothing but raw data
   in newly allocated space reaches the disk between flushes; archives are created with the
   file-space strategy "none" (freed space is never reused), so no write lands on bytes that
   the last flushed state still references.
4. Files keep the HDF5 1.8 superblock (version 2): with ``libver="latest"`` libhdf5 marks the
   superblock "open for writing" and a killed writer leaves a file nobody can open without
   ``h5clear``.

libhdf5 has no atomic commit, so a kill landing inside the last, small flush can in principle
still tear the index; that is the residual risk (none seen in 800 random kills of a writer
appending runs back to back). :func:`compact` copies the finished runs of an archive into a
clean file, dropping torn or stale groups and reclaiming the space of replaced runs. Single-run
files are written to a temporary file that is renamed into place, so readers never see one
half-written.
"""

from .identity import (
    Provenance,
    canonical_json,
    config_sha256,
    identity_config,
    identity_json,
    provenance,
    run_id,
    utc_now,
)
from .layout import (
    FORMAT,
    FORMAT_VERSION,
    PLANT_ATTRS,
    STATUSES,
    TABLE1_DTYPE,
    TRAJECTORIES,
    ArchiveError,
    ArchiveExistsError,
    StoredRun,
    Table,
)
from .single import save_run, write_single_run
from .store import (
    Archive,
    compact,
    completed_ids,
    list_runs,
    load_result,
    load_run,
    open_archive,
    read_table,
    require_free_space,
)

__all__ = [
    "FORMAT",
    "FORMAT_VERSION",
    "PLANT_ATTRS",
    "STATUSES",
    "TABLE1_DTYPE",
    "TRAJECTORIES",
    "Archive",
    "ArchiveError",
    "ArchiveExistsError",
    "Provenance",
    "StoredRun",
    "Table",
    "canonical_json",
    "compact",
    "completed_ids",
    "config_sha256",
    "identity_config",
    "identity_json",
    "list_runs",
    "load_result",
    "load_run",
    "open_archive",
    "provenance",
    "read_table",
    "require_free_space",
    "run_id",
    "save_run",
    "utc_now",
    "write_single_run",
]

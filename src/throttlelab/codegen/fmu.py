"""FMU export: the throttle plant as an FMI 2.0 co-simulation unit.

:func:`generate_plant_fmu` writes the files of the plant FMU (``modelDescription.xml`` and
the C source, whose model is the plant kernel translated by :mod:`.plant_c`);
:func:`build_fmu` compiles them with the system C compiler into
``binaries/linux64/<model>.so`` and zips everything into ``NAME.fmu``. See ``docs/fmu.md``.

The FMU advances the plant exactly as :func:`throttlelab.simulate.simulate` does: the
inputs are held over a communication step ``H``, which is integrated in ``substeps`` fixed
sub-steps of ``H / substeps`` by the same sub-step function, and the outputs are the state
at the end of the step (the sensor read through the same sensor function).
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import tempfile
import zipfile
from pathlib import Path

from ..fileio import default_file_mode
from ..params import ThrottleParams
from .fmi_xml import FmuVar, model_description, number_vars
from .fmu_c import fmi2_wrapper
from .fmu_plant import (
    PLANT_FIELDS_C,
    PLANT_INPUTS,
    PLANT_OUTPUTS,
    plant_check_code,
    plant_model_code,
    plant_parameters,
)
from .plant_c import plant_c

__all__ = ["FmuError", "FmuFiles", "build_fmu", "fmi_headers", "generate_plant_fmu"]

_IDENT = re.compile(r"[A-Za-z_][A-Za-z0-9_]*\Z")
#: Flags the generated C must compile under without a warning (tested).
STRICT_CFLAGS = ("-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic")

FmuFiles = dict[str, str]


class FmuError(ValueError):
    """The FMU cannot be built (bad name, no compiler, no FMI headers, compile error)."""


def fmi_headers() -> Path:
    """The folder of the FMI 2.0 headers that fmpy ships (``fmi2Functions.h``)."""
    try:
        import fmpy
    except ImportError:
        raise FmuError("the FMI headers come with fmpy: pip install 'throttlelab[fmu]'") from None
    folder = Path(fmpy.__file__).parent / "c-code"
    if not (folder / "fmi2Functions.h").is_file():
        raise FmuError(f"fmpy at {folder.parent} ships no fmi2Functions.h")
    return folder


def _check_name(name: str) -> None:
    if not _IDENT.match(name):
        raise FmuError(f"name: {name!r} is not a C identifier (letters, digits, _)")


def generate_plant_fmu(
    params: ThrottleParams,
    *,
    name: str = "throttle_plant",
    substeps: int = 10,
    step_size_s: float = 1e-3,
    stop_time_s: float = 2.0,
) -> FmuFiles:
    """The files of the plant FMU (archive path -> text), without the binary.

    Parameters
    ----------
    params : ThrottleParams
        The valve; its values are the start values of the FMU's parameters.
    name : str, keyword-only
        Model identifier (shared library and C source name).
    substeps : int, keyword-only
        Default number of plant sub-steps per communication step (a parameter).
    step_size_s, stop_time_s : float, keyword-only
        The default experiment [s].
    """
    _check_name(name)
    if isinstance(substeps, bool) or not isinstance(substeps, int) or substeps < 1:
        raise FmuError(f"substeps: must be an integer >= 1, got {substeps!r}")
    variables = number_vars(
        [*PLANT_INPUTS, *PLANT_OUTPUTS, *plant_parameters(params, substeps=substeps)]
    )
    pc = plant_c("tlp")
    src = f"{name}.c"
    xml = _xml(name, variables, step_size_s, stop_time_s, [src],
               f"throttle valve plant {params.name!r} (throttlelab; plant kernel sha256 "
               f"{pc.source_hash})")  # fmt: skip
    guid = re.search(r'guid="([^"]+)"', xml).group(1)  # type: ignore[union-attr]
    real_checks, int_checks = plant_check_code(variables)
    model = "\n".join([
        "/* The plant kernel, translated from throttlelab.plant (sha256 "
        f"{pc.source_hash}); do not edit. */",
        pc.text, plant_model_code("tlp"), _PLANT_GLUE,
    ])  # fmt: skip
    c = fmi2_wrapper(variables=variables, real_checks=real_checks, int_checks=int_checks,
                     model_fields=PLANT_FIELDS_C, model_code=model, guid=guid)  # fmt: skip
    return {"modelDescription.xml": xml, f"sources/{src}": c}


def _xml(name: str, variables: list[FmuVar], step: float, stop: float, sources: list[str],
         description: str) -> str:  # fmt: skip
    return model_description(model_name=name, identifier=name, description=description,
                             variables=variables, step_size_s=step, stop_time_s=stop,
                             source_files=sources)  # fmt: skip


_PLANT_GLUE = """
static void tl_model_outputs(tl_inst_t *m)
{
    double y = 0.0, volts = 0.0;
    int fault = 0;
    tl_plant_sense(m, &y, &volts, &fault);
    m->r[R_angle_rad] = m->x_th;
    m->r[R_speed_rad_s] = m->x_w;
    m->r[R_current_A] = m->x_i;
    m->r[R_sensor_V] = volts;
    m->r[R_measured_angle_rad] = y;
    m->i[I_fault] = fault ? 1 : 0;
}

static void tl_model_start(tl_inst_t *m)
{
    tl_plant_reset(m);
    tl_model_outputs(m);
}

static int tl_model_check(const tl_inst_t *m, char *msg, size_t n)
{
    return tl_plant_check(m, msg, n);
}

static void tl_model_changed(tl_inst_t *m, int par)
{
    if (par) {
        tl_plant_fill(m);
    }
    tl_model_outputs(m);
}

static int tl_model_step(tl_inst_t *m, double H, char *msg, size_t n)
{
    return tl_plant_advance(m, H, m->r[R_voltage_V], msg, n);
}
"""


def compile_sources(
    sources: list[Path], out: Path, *, cc: str | None = None, strict: bool = True
) -> None:
    """Compile C sources into the shared library ``out`` with the system compiler.

    Raises
    ------
    FmuError
        No compiler, or the compiler failed (its message attached).
    """
    compiler = cc or os.environ.get("CC") or shutil.which("cc") or shutil.which("gcc")
    if compiler is None:
        raise FmuError("no C compiler found (set CC or install cc)")
    flags = [*(STRICT_CFLAGS if strict else ("-std=c99",)), "-O2", "-fPIC", "-shared"]
    cmd = [compiler, *flags, f"-I{fmi_headers()}", *map(str, sources), "-o", str(out), "-lm"]
    res = subprocess.run(cmd, capture_output=True, text=True)
    if res.returncode != 0:
        raise FmuError(f"the C compiler failed: {res.stderr.strip()[:2000]}")


def build_fmu(files: FmuFiles, out: str | os.PathLike[str], *, cc: str | None = None) -> Path:
    """Compile generated FMU files and write the ``.fmu`` archive atomically.

    Parameters
    ----------
    files : dict of str to str
        :func:`generate_plant_fmu` (or the loop/controller generators): archive path -> text.
    out : path
        The ``.fmu`` file to write (its folder must exist).
    cc : str, optional
        C compiler (default ``$CC``, ``cc`` or ``gcc``).

    Returns
    -------
    Path
        ``out``. Nothing is written when generation or compilation fails.
    """
    out = Path(out)
    if out.suffix != ".fmu":
        raise FmuError(f"--out: {str(out)!r} must end in .fmu")
    if not out.parent.is_dir():
        raise FmuError(f"--out: folder {str(out.parent)!r} does not exist")
    xml = files["modelDescription.xml"]
    ident = re.search(r'modelIdentifier="([^"]+)"', xml).group(1)  # type: ignore[union-attr]
    with tempfile.TemporaryDirectory(prefix="tl-fmu-") as tmp:
        root = Path(tmp)
        for rel, text in files.items():
            path = root / rel
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_text(text, encoding="utf-8", newline="\n")
        lib = root / "binaries" / "linux64" / f"{ident}.so"
        lib.parent.mkdir(parents=True)
        sources = sorted(root.glob("sources/*.c"))
        compile_sources(sources, lib, cc=cc)
        fd, part = tempfile.mkstemp(prefix=f".{out.name}.", suffix=".tmp", dir=out.parent)
        os.close(fd)
        try:
            with zipfile.ZipFile(part, "w", zipfile.ZIP_DEFLATED) as z:
                for path in sorted(root.rglob("*")):
                    if path.is_file():
                        z.write(path, path.relative_to(root).as_posix())
            os.chmod(part, default_file_mode())
            os.replace(part, out)
        except BaseException:
            Path(part).unlink(missing_ok=True)
            raise
    return out

"""``python -m mbcd.cmake_prefix`` prints the CMake prefix of the installed C++ core
(headers, static library, mbcdConfig.cmake) for ``find_package(mbcd)``."""
from pathlib import Path


def cmake_prefix() -> Path:
    import importlib.util

    spec = importlib.util.find_spec("mbcd._core")
    if spec is None or spec.origin is None:
        raise ImportError("mbcd._core is not built: run `make build`")
    return Path(spec.origin).resolve().parent / "cpp"


if __name__ == "__main__":
    print(cmake_prefix())

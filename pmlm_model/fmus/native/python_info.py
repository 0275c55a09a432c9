"""What the native binaries ask an interpreter they may load (``python -I -c <this file>``).

Prints ``version=X.Y``; then, for Python 3.10 and newer, ``lib=<path>`` for each place its
shared library may be (best first) and ``home=<sys.base_prefix>``. Written for any Python
(no f-string, nothing after the version line runs on an older one), so that the binary
can say which version it found.
"""

import os
import sys

print("version=%d.%d" % sys.version_info[:2])  # noqa: UP031 (any Python reads this)
if sys.version_info >= (3, 10):  # noqa: UP036 (run by older Pythons too)
    import sysconfig

    var = sysconfig.get_config_var
    if os.name == "nt":
        names = ["python3%d.dll" % sys.version_info[1], "python3.dll"]  # noqa: UP031
    else:
        names = [var("INSTSONAME"), var("LDLIBRARY")]
    libdir = var("LIBDIR") or ""
    dirs = [libdir, os.path.join(libdir, var("MULTIARCH") or ""), sys.base_prefix,
            os.path.dirname(sys._base_executable)]
    for d in dirs:
        for n in names:
            if d and n and (n.endswith(".dll") or ".so" in n):
                print("lib=" + os.path.join(d, n))
    print("home=" + sys.base_prefix)

"""Point the ROS 2 wheels' rosidl Python CMake exports at this Python and numpy.

The `*__rosidl_generator_pyExport.cmake` files of the PyPI ROS 2 wheels name the include
directories of the machine that built the wheels (e.g. /opt/python/cp311-cp311/include/...);
CMake stops at its generate step when they do not exist. This rewrites them to the running
interpreter's include directory and numpy's, in the prefix given (default: sys.prefix).
Idempotent.  python scripts/fix_rosidl_cmake.py [PREFIX]
"""
import glob
import os
import re
import sys
import sysconfig

import numpy


def main() -> int:
    prefix = sys.argv[1] if len(sys.argv) > 1 else sys.prefix
    wanted = f'{sysconfig.get_paths()["include"]};{numpy.get_include()}'
    pattern = re.compile(r'INTERFACE_INCLUDE_DIRECTORIES "[^"]*python3[^"]*"')
    changed = 0
    for path in glob.glob(os.path.join(prefix, 'share', '*', 'cmake',
                                       '*__rosidl_generator_pyExport.cmake')):
        with open(path, encoding='utf-8') as stream:
            text = stream.read()
        fixed = pattern.sub(f'INTERFACE_INCLUDE_DIRECTORIES "{wanted}"', text)
        if fixed != text:
            with open(path, 'w', encoding='utf-8') as stream:
                stream.write(fixed)
            changed += 1
    print(f'fix_rosidl_cmake: {changed} file(s) rewritten under {prefix}')
    return 0


if __name__ == '__main__':
    sys.exit(main())

"""`colcon build` of a workspace holding this package, as a ROS user would run it."""
import os
import shutil
import subprocess
import sys

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
COLCON = os.path.join(ROOT, '.venv-colcon', 'bin', 'colcon')


@pytest.mark.skipif(not os.path.exists(COLCON), reason='make test installs colcon in .venv-colcon')
def test_colcon_build_installs_the_ament_python_layout(tmp_path):
    src = tmp_path / 'ws' / 'src'
    src.mkdir(parents=True)
    shutil.copytree(ROOT, src / 'contour_net',
                    ignore=shutil.ignore_patterns('.venv*', '.git', 'out', 'data', '*.egg-info', 'build',
                                                  '__pycache__', '.pytest_cache'))
    env = dict(os.environ, AMENT_PREFIX_PATH=sys.prefix)
    proc = subprocess.run([COLCON, 'build'], cwd=tmp_path / 'ws', env=env, capture_output=True, text=True,
                          timeout=600)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    install = tmp_path / 'ws' / 'install' / 'contour_net'
    assert (install / 'share' / 'ament_index' / 'resource_index' / 'packages' / 'contour_net').is_file()
    assert (install / 'share' / 'contour_net' / 'package.xml').is_file()
    assert (install / 'share' / 'contour_net' / 'config' / 'contour_net_3d.yaml').is_file()
    for executable in ('contour-net', 'cpg_node', 'sim_node', 'classifier_node', 'contact_node', 'dynamixel_node',
                       'dynamixel_emulator', 'marker_node'):                       # where `ros2 run` looks
        assert (install / 'lib' / 'contour_net' / executable).is_file(), executable
    assert (install / 'share' / 'contour_net' / 'config' / 'real_antenna.yaml').is_file()
    assert (install / 'share' / 'contour_net' / 'msg_docs' / 'README.md').is_file()
    site = next(install.glob('lib/python3*/site-packages'))
    from contour_net.recognition.models import PACKAGED_MODELS
    for model in PACKAGED_MODELS.values():
        assert (site / 'contour_net' / 'recognition' / 'models' / model).is_file(), model
    # The installed package runs and finds its config through the ament index.
    run_env = dict(os.environ, PYTHONPATH=str(site), AMENT_PREFIX_PATH=f'{install}{os.pathsep}{sys.prefix}')
    probe = subprocess.run([sys.executable, '-c', 'import contour_net.model.params as p; print(p.config_dir())'],
                           cwd=tmp_path, env=run_env, capture_output=True, text=True, timeout=120)
    assert probe.returncode == 0, probe.stderr
    assert probe.stdout.strip() == str(install / 'share' / 'contour_net' / 'config')
    # The installed cpg_node executable starts, and refuses a bad parameter with its reason (run
    # by the project's interpreter: its shebang is colcon's, which has no numpy or rclpy).
    refused = subprocess.run([sys.executable, str(install / 'lib' / 'contour_net' / 'cpg_node'),
                              '--ros-args', '-p', 'gamma:=-1.0'],
                             cwd=tmp_path, env=run_env, capture_output=True, text=True, timeout=120)
    assert refused.returncode == 2 and 'gamma' in refused.stderr, refused.stderr

"""ament_python packaging of contour_net (also plain pip-installable)."""
from glob import glob

from setuptools import find_packages, setup

PACKAGE = 'contour_net'

setup(
    name=PACKAGE,
    version='0.1.0',
    packages=find_packages(include=['contour_net', 'contour_net.*', 'sim_bridge', 'sim_bridge.*']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + PACKAGE]),
        ('share/' + PACKAGE, ['package.xml']),
        ('share/' + PACKAGE + '/config', sorted(glob('config/*.yaml') + glob('config/*.json'))),
        ('share/' + PACKAGE + '/msg_docs', sorted(glob('msg_docs/*.md'))),
    ],
    package_data={'contour_net.recognition.models': ['*.npz']},
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='contour_net developers',
    maintainer_email='dev@contour-net.local',
    description='Contour-Net: tactile contour tracing and shape recognition for a robot antenna',
    license='Apache-2.0',
    tests_require=['pytest'],
    entry_points={
        'console_scripts': [
            'contour-net = contour_net.__main__:main',
            'cpg_node = contour_net.nodes.cpg_node:main',
            'classifier_node = contour_net.nodes.classifier_node:main',
            'contact_node = contour_net.nodes.contact_node:main',
            'marker_node = contour_net.nodes.marker_node:main',
            'dynamixel_node = contour_net.nodes.dynamixel_node:main',
            'sim_node = sim_bridge.sim_node:main',
            'dynamixel_emulator = sim_bridge.emulator_node:main',
        ],
    },
)

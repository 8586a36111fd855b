"""Install the andor_planner package (ament_python; also works with plain pip)."""
from glob import glob

from setuptools import find_packages, setup

PACKAGE = 'andor_planner'

setup(
    name=PACKAGE,
    version='0.1.0',
    packages=find_packages(exclude=['test', 'test.*']),
    # The dashboard's pages, scripts and style, served from the installed package.
    package_data={PACKAGE + '.web': ['static/*']},
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + PACKAGE]),
        ('share/' + PACKAGE, ['package.xml']),
        ('share/' + PACKAGE + '/graphs', glob('graphs/*.txt')),
        ('share/' + PACKAGE + '/config', glob('config/*.yaml') + glob('config/*.xml')),
        ('share/' + PACKAGE + '/launch', glob('launch/*.launch.py')),
        # `ros2 run andor_planner <exe>` runs <prefix>/lib/andor_planner/<exe>. These small
        # wrappers make that true after `colcon build` and after a plain `pip install .`.
        ('lib/' + PACKAGE, glob('scripts/ros2_run/*')),
    ],
    install_requires=['setuptools', 'PyYAML', 'rich', 'aiohttp'],
    extras_require={'test': ['pytest', 'hypothesis', 'selenium']},
    zip_safe=True,
    maintainer='andor_planner maintainers',
    maintainer_email='maintainers@andor-planner.example.org',
    description='Hierarchical AND/OR graph task planner for human-robot collaboration.',
    license='MIT',
    entry_points={
        'console_scripts': [
            'andor = andor_planner.cli:main',
            'planner_node = andor_planner.ros.planner_node:main',
            'example_executor = andor_planner.ros.example_executor:main',
            'dashboard = andor_planner.ros.dashboard:main',
        ],
    },
)

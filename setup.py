from glob import glob

from setuptools import find_packages, setup

package_name = 'cfs_planner'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', glob('config/*.yaml')),
        ('share/' + package_name + '/config/scenes', glob('config/scenes/*.yaml')),
        ('share/' + package_name + '/config/scenes/maps', glob('config/scenes/maps/*.yaml')),
        # Nav2's maps (Apache-2.0, see maps/README.md): map scenes, tests, demo, benchmark.
        ('share/' + package_name + '/maps',
         glob('maps/*.yaml') + glob('maps/*.pgm') + glob('maps/*.png') + ['maps/README.md']),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='cfs_planner maintainers',
    maintainer_email='maintainers@cfs-planner.dev',
    description='Convex Feasible Set path planner with a ROS 2 node.',
    license='Apache-2.0',
    tests_require=['pytest'],
    entry_points={
        'console_scripts': [
            'planner_node = cfs_planner.ros.node:main',
            'scenario_publisher = cfs_planner.ros.scenario_publisher:main',
        ],
    },
)

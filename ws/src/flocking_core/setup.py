from glob import glob

from setuptools import find_packages, setup

package_name = 'flocking_core'

setup(
    name=package_name,
    version='0.2.0',
    packages=find_packages(exclude=['test', 'test.*']),
    package_data={package_name: ['ld/robots/*.yaml', 'world/worlds/*.yaml', 'optimize/experiments/*.yaml',
                                'optimize/*.json', 'vision/conditions/*.yaml']},
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/ld/robots', glob(package_name + '/ld/robots/*.yaml')),
        ('share/' + package_name + '/world/worlds', glob(package_name + '/world/worlds/*.yaml')),
        ('share/' + package_name + '/optimize/experiments', glob(package_name + '/optimize/experiments/*.yaml')),
    ],
    install_requires=['setuptools'],
    zip_safe=False,
    maintainer='LD Flocking Maintainers',
    maintainer_email='maintainers@ld-flocking.org',
    description='ROS-free cores of the LD flocking stack.',
    license='Apache-2.0',
    extras_require={'test': ['pytest']},
    entry_points={
        'console_scripts': [
        ],
    },
)

from glob import glob

from setuptools import find_packages, setup

package_name = 'swarm_sim'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test', 'test.*']),
    package_data={package_name: ['worlds/*.yaml']},
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/launch', glob('launch/*.launch.py')),
        ('share/' + package_name + '/worlds', glob(package_name + '/worlds/*.yaml')),
    ],
    install_requires=['setuptools'],
    zip_safe=False,
    maintainer='LD Flocking Maintainers',
    maintainer_email='maintainers@ld-flocking.org',
    description='Batch simulator of a differential-drive robot swarm and its ROS 2 node.',
    license='Apache-2.0',
    extras_require={'test': ['pytest']},
    entry_points={
        'console_scripts': [
            'swarm_sim = swarm_sim.sim_node:main',
        ],
    },
)

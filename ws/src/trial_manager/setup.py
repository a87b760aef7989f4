from glob import glob

from setuptools import find_packages, setup

package_name = 'trial_manager'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test', 'test.*']),
    package_data={package_name: ['experiments/*.yaml']},
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/launch', glob('launch/*.launch.py')),
        ('share/' + package_name + '/experiments', glob(package_name + '/experiments/*.yaml')),
    ],
    install_requires=['setuptools'],
    zip_safe=False,
    maintainer='LD Flocking Maintainers',
    maintainer_email='maintainers@ld-flocking.org',
    description='Trial manager, the flock command line and the off-line parameter optimiser.',
    license='Apache-2.0',
    extras_require={'test': ['pytest']},
    entry_points={
        'console_scripts': [
            'trial_manager = trial_manager.manager_node:main',
            'flock = trial_manager.cli:main',
        ],
    },
)

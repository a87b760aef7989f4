from setuptools import find_packages, setup

package_name = 'overhead_tracker'

setup(
    name=package_name,
    version='0.2.0',
    packages=find_packages(exclude=['test', 'test.*']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
    ],
    install_requires=['setuptools'],
    zip_safe=False,
    maintainer='LD Flocking Maintainers',
    maintainer_email='maintainers@ld-flocking.org',
    description='The overhead camera tracker node: tracked poses and every robot\'s emulated sensing.',
    license='Apache-2.0',
    extras_require={'test': ['pytest']},
    entry_points={
        'console_scripts': [
            'overhead_tracker = overhead_tracker.tracker_node:main',
        ],
    },
)

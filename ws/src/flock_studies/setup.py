from setuptools import find_packages, setup

package_name = 'flock_studies'

setup(
    name=package_name,
    version='0.2.0',
    packages=find_packages(exclude=['test', 'test.*']),
    package_data={package_name: ['findings_exp/*.yaml']},
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
    ],
    install_requires=['setuptools'],
    zip_safe=False,
    maintainer='LD Flocking Maintainers',
    maintainer_email='maintainers@ld-flocking.org',
    description='Studies.',
    license='Apache-2.0',
    extras_require={'test': ['pytest']},
)

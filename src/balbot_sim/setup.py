from setuptools import find_packages, setup

package_name = 'balbot_sim'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='balbot maintainers',
    maintainer_email='maintainers@balbot.dev',
    description=(
        'Simulated twin: integrates the nonlinear equations of motion and publishes the same sensor '
        'topics as the robot; and the emulated robot, the same physics behind the robot\'s own devices.'
    ),
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'sim_node = balbot_sim.sim_node:main',
            'emulator_node = balbot_sim.emulator_node:main',
        ],
    },
)

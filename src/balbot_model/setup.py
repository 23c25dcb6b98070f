from glob import glob

from setuptools import find_packages, setup

package_name = 'balbot_model'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/parameter_sets', glob('balbot_model/parameter_sets/*.yaml')),
        # Tolerances of a set (balbot_controller.robustness): a subfolder, so that they are no parameter set.
        ('share/' + package_name + '/parameter_sets/tolerances',
         glob('balbot_model/parameter_sets/tolerances/*.yaml')),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    package_data={package_name: ['parameter_sets/*.yaml', 'parameter_sets/tolerances/*.yaml']},
    maintainer='balbot maintainers',
    maintainer_email='maintainers@balbot.dev',
    description=(
        'Parameters, nonlinear equations of motion, linearization and motor model of the balbot '
        'two-wheeled inverted pendulum (no rclpy).'
    ),
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
        ],
    },
)

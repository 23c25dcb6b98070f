from setuptools import find_packages, setup

package_name = 'balbot_controller'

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
    description='LQR design (python-control) and the event-driven balance controller node.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'design_report = balbot_controller.design_report:main',
            'region_of_attraction = balbot_controller.region_of_attraction:main',
            'physical_limit = balbot_controller.physical_limit:main',
            'robustness = balbot_controller.robustness:main',
            'lqr_node = balbot_controller.lqr_node:main',
            'mpc_node = balbot_controller.mpc_node:main',
        ],
    },
)

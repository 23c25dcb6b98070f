from setuptools import find_packages, setup

package_name = 'balbot_estimator'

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
    description='Two-state Kalman tilt and gyro-bias estimator (filterpy) forming the full balance state.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'kalman_node = balbot_estimator.kalman_node:main',
        ],
    },
)

from setuptools import find_packages, setup

package_name = 'balbot_driver'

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
        'Hardware drivers: MPU-6050 IMU over I2C (smbus2), wheel encoders and the Pololu Qik 2s9v1 '
        'over serial (pyserial).'
    ),
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'imu_node = balbot_driver.imu_node:main',
            'encoder_node = balbot_driver.encoder_node:main',
            'qik_node = balbot_driver.qik_node:main',
        ],
    },
)

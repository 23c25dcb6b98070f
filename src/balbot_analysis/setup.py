from setuptools import find_packages, setup

package_name = 'balbot_analysis'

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
    description='rosbag2 recording, paper-style analysis and plots, and sensor calibration for balbot.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'recorder_node = balbot_analysis.recorder_node:main',
            'analyze = balbot_analysis.analyze:main',
            'calibrate = balbot_analysis.calibrate:main',
            'identify = balbot_analysis.identify:main',
            'recover = balbot_analysis.recover:main',
            'viz_node = balbot_analysis.viz_node:main',
        ],
    },
)
